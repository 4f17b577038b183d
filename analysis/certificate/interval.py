"""Rigorous vectorised interval arithmetic on float64 boxes and a branch and bound over batches of boxes.

An interval is a pair of float64 arrays ``(lo, hi)``; every function here returns an enclosure of the exact
(real-number) result for every real point of its argument intervals.

How rigour is ensured
---------------------
* **Elementary operations** (``iadd``, ``isub``, ``imul``, powers) are computed in float64 and then moved
  outwards by four ulps plus ``2^-1021`` (:func:`down`, :func:`up`; as rigorous as ``np.nextafter``, cheaper and
  free of subnormal operands). A float64 operation errs by less than one ulp in any rounding mode, so the result
  encloses the exact one. Even powers are exact interval powers: ``[-a, a]^2 = [0, a^2]``. Inside the monomial
  tables the absolute term is dropped: box endpoints are first widened away from zero to ``|x| >= snap`` so that
  no product of non-zero factors can underflow (``snap^degree >= 2^-960``).
* **Coefficients** are exact rationals (``fractions.Fraction``, python-flint ``fmpq``, ints or floats). Each is
  stored as its nearest double ``c`` and a radius ``r >= |exact - c|`` rounded up.
* **Sums of products** (monomials times coefficients, in midpoint-radius form: two sparse matrix products) are
  computed in float64 in any order and widened by the a priori bound of Higham (2002, Sec. 3.1, valid for every
  summation order and FMA): ``|fl(x.y) - x.y| <= gamma_k |x|.|y| + k eta``, ``gamma_k = k u / (1 - k u)``; we use
  ``2 gamma_k`` with ``u = 2^-52`` (any rounding mode) and ``2^-1000 (1 + sum |c|) >> k eta``. This assumes IEEE
  binary64 with gradual underflow, which :func:`check_fp_environment` tests at import.
* Non-finite results (overflow, ``0 * inf``) become ``[-inf, inf]``: never proven, never discarded.

Enclosure of ``p`` over a box ``X`` with centre ``c`` (:meth:`PolySet.enclose`): the natural form (monomials of
interval powers) ∩ the mean-value form ``p(c) + sum_i dp/dx_i(X) (X_i - c_i)`` (exact gradient polynomials; excess
width ``O(width^2)``) ∩ optionally the second-order Taylor form with the exact Hessian (:func:`_taylor2`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
from scipy import sparse

__all__ = ["check_fp_environment", "down", "up", "iadd", "isub", "imul", "ipowers", "as_fraction"]
__all__ += ["rational_bounds", "PolySet", "Enclosure", "Search", "BnBResult", "branch_and_bound"]

_REL, _ABS, _INF = 2.0**-50, 2.0**-1021, np.inf


def check_fp_environment() -> None:
    """Raise ``RuntimeError`` unless float64 arithmetic has gradual underflow (no flush-to-zero)."""
    tiny = np.array([2.0**-1022, 2.0**-1074])
    if not ((tiny * 0.5)[0] == 2.0**-1023 and (tiny * 1.0)[1] > 0):
        raise RuntimeError("float64 subnormals are flushed to zero: the interval bounds would not be rigorous")


check_fp_environment()


def down(x, rel: bool = False):
    """Rigorous lower bound of every real within one ulp of ``x``: ``x - (|x| 2^-50 + 2^-1021)``.

    A float64 result errs by less than one ulp in every rounding mode (``2^-52 |x|``, or ``2^-1074`` when a product
    underflows); four ulps plus a tiny normal number, subtracted with rounding, stay below the exact value.
    ``rel=True`` drops ``2^-1021``: valid for sums and differences (a subnormal sum is exact) and for products
    that cannot underflow. ``inf`` and ``NaN`` give ``NaN`` or ``-inf`` (both later read as unbounded).

    Parameters
    ----------
    x : float or ndarray
        Float64 result(s) of one rounded operation.
    rel : bool, default False
        Drop the absolute term ``2^-1021`` (only where no underflow can occur, see above).

    Returns
    -------
    float or ndarray
        The lower bound, shaped like ``x``.
    """
    return x - np.abs(x) * _REL if rel else x - (np.abs(x) * _REL + _ABS)


def up(x, rel: bool = False):
    """Rigorous upper bound of every real within one ulp of ``x`` (see :func:`down`).

    Parameters
    ----------
    x : float or ndarray
        Float64 result(s) of one rounded operation.
    rel : bool, default False
        Drop the absolute term ``2^-1021`` (only where no underflow can occur, see :func:`down`).

    Returns
    -------
    float or ndarray
        The upper bound, shaped like ``x``.
    """
    return x + np.abs(x) * _REL if rel else x + (np.abs(x) * _REL + _ABS)


@np.errstate(all="ignore")
def iadd(alo, ahi, blo, bhi):
    """Interval sum ``[alo, ahi] + [blo, bhi]``, outward rounded.

    Parameters
    ----------
    alo, ahi : float or ndarray
        Lower and upper endpoints of the first operand.
    blo, bhi : float or ndarray
        Lower and upper endpoints of the second operand (broadcast against the first).

    Returns
    -------
    lo, hi : float or ndarray
        Endpoints of an enclosure of the sum.
    """
    return down(alo + blo, True), up(ahi + bhi, True)


@np.errstate(all="ignore")
def isub(alo, ahi, blo, bhi):
    """Interval difference ``[alo, ahi] - [blo, bhi]``, outward rounded.

    Parameters
    ----------
    alo, ahi : float or ndarray
        Lower and upper endpoints of the minuend.
    blo, bhi : float or ndarray
        Lower and upper endpoints of the subtrahend (broadcast against the minuend).

    Returns
    -------
    lo, hi : float or ndarray
        Endpoints of an enclosure of the difference.
    """
    return down(alo - bhi, True), up(ahi - blo, True)


@np.errstate(all="ignore")
def imul(alo, ahi, blo, bhi, rel: bool = False):
    """Interval product, outward rounded (NaN from ``0 * inf`` propagates).

    ``rel=True``: the caller guarantees that no product of non-zero operands underflows (see :func:`down`).

    Parameters
    ----------
    alo, ahi : float or ndarray
        Lower and upper endpoints of the first factor.
    blo, bhi : float or ndarray
        Lower and upper endpoints of the second factor (broadcast against the first).
    rel : bool, default False
        Round relatively only (no absolute term; see above).

    Returns
    -------
    lo, hi : float or ndarray
        Endpoints of an enclosure of the product.
    """
    p1, p2, p3, p4 = alo * blo, alo * bhi, ahi * blo, ahi * bhi
    lo = np.minimum(np.minimum(p1, p2), np.minimum(p3, p4))
    hi = np.maximum(np.maximum(p1, p2), np.maximum(p3, p4))
    return down(lo, rel), up(hi, rel)


@np.errstate(all="ignore")
def ipowers(lo, hi, degree: int, rel: bool = False):
    """Interval powers ``[lo, hi]^k``, ``k = 0 .. degree`` (even powers >= 0), shape ``lo.shape + (degree + 1,)``.

    ``rel=True``: the caller guarantees that the powers of the non-zero endpoints do not underflow (:func:`down`).

    Parameters
    ----------
    lo, hi : array_like
        Lower and upper endpoints of the base intervals (same shape).
    degree : int
        Highest power.
    rel : bool, default False
        Round relatively only (no absolute term; see above).

    Returns
    -------
    plo, phi : ndarray
        Endpoints of ``[lo, hi]^k`` in the last axis (``k = 0`` gives ``[1, 1]``), shape
        ``lo.shape + (degree + 1,)``.
    """
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    plo, phi = np.ones(lo.shape + (degree + 1,)), np.ones(lo.shape + (degree + 1,))
    alo, ahi = np.abs(lo), np.abs(hi)
    dl, ul, dh, uh = alo, alo, ahi, ahi  # |lo|^k rounded down / up, |hi|^k rounded down / up
    pos, neg = lo >= 0, hi <= 0
    for k in range(1, degree + 1):
        if k > 1:
            dl, ul = np.maximum(down(dl * alo, rel), 0.0), up(ul * alo, rel)
            dh, uh = np.maximum(down(dh * ahi, rel), 0.0), up(uh * ahi, rel)
        if k % 2:
            plo[..., k] = np.where(pos, dl, -ul)
            phi[..., k] = np.where(hi >= 0, uh, -dh)
        else:
            plo[..., k] = np.where(pos, dl, np.where(neg, dh, 0.0))
            phi[..., k] = np.where(pos, uh, np.where(neg, ul, np.maximum(ul, uh)))
    return plo, phi


def as_fraction(c) -> Fraction:
    """Exact rational value of an int, float, ``Fraction`` or python-flint ``fmpq`` (``TypeError`` otherwise)."""
    if isinstance(c, Fraction):
        return c
    if isinstance(c, int | np.integer) and not isinstance(c, bool):
        return Fraction(int(c))
    if isinstance(c, float | np.floating):
        return Fraction(float(c))  # ValueError / OverflowError for nan / inf
    if hasattr(c, "p") and hasattr(c, "q"):
        return Fraction(int(c.p), int(c.q))
    raise TypeError(f"not an exact number: {c!r}")


def rational_bounds(c) -> tuple[float, float]:
    """Return the tightest float64 interval ``[lo, hi]`` that contains the exact rational ``c``."""
    q = as_fraction(c)
    f = float(q)  # correctly rounded (OverflowError beyond the float64 range)
    exact = Fraction(f)
    if exact == q:
        return f, f
    return (f, float(np.nextafter(f, _INF))) if exact < q else (float(np.nextafter(f, -_INF)), f)


def _mid_rad(q: Fraction) -> tuple[float, float]:
    f = float(q)
    return f, rational_bounds(abs(q - Fraction(f)))[1]


@dataclass(frozen=True)
class Enclosure:
    """Enclosures of every polynomial of a :class:`PolySet` over ``N`` boxes.

    Attributes
    ----------
    lo, hi : (N, m) ndarray
        Range enclosure over each box.
    grad_lo, grad_hi : (N, m, n) ndarray
        Enclosure of the gradient over each box.
    centre : (N, n) ndarray
        The expansion point of each box (a float64 point inside it); ``cval_lo, cval_hi`` (N, m): the value there.
    """

    lo: np.ndarray
    hi: np.ndarray
    grad_lo: np.ndarray
    grad_hi: np.ndarray
    centre: np.ndarray
    cval_lo: np.ndarray
    cval_hi: np.ndarray


def _finite(lo, hi):
    return np.where(np.isfinite(lo), lo, -_INF), np.where(np.isfinite(hi), hi, _INF)


def _parent(e):
    """Drop the last non-zero exponent of ``e`` (``None`` for the constant): its parent in the product tree."""
    nz = [i for i, k in enumerate(e) if k]
    return e[: nz[-1]] + (0,) * (len(e) - nz[-1]) if nz else None


class _Tree:
    """Product tree of a monomial set: each monomial is its parent (last non-zero exponent dropped) times a power.

    ``cols`` are polynomials (exponent tuple -> Fraction) over the tree; the interval table is monomial-major,
    shape (size, N), so the gathers of the tree are contiguous rows.
    """

    def __init__(self, cols, nvars):
        n, monos = nvars, {(0,) * nvars}.union(*cols)
        todo = list(monos)
        while todo:  # close under the parent map
            e = todo.pop()
            par = _parent(e)
            if par is not None and par not in monos:
                monos.add(par)
                todo.append(par)
        order = sorted(monos, key=lambda e: (sum(1 for k in e if k), e))
        index = {e: k for k, e in enumerate(order)}
        self.size, self.nvars, self.ncol = len(order), n, len(cols)
        self.zero = np.array([not col for col in cols], dtype=bool)[:, None]  # the zero polynomial is exact
        self.dmax = max([max(e, default=0) for e in order] + [1])
        # |endpoints| >= snap and degree <= deg: every non-zero product >= 2^-960, a normal number
        self.snap = 2.0 ** -min(60, 960 // max([sum(e) for e in order] + [1]))
        nzc = np.array([sum(1 for k in e if k) for e in order])
        self.levels = []
        for lev in range(1, n + 1):
            idx = np.flatnonzero(nzc == lev)
            if idx.size:
                last = [max(i for i, x in enumerate(order[k]) if x) for k in idx]
                par = np.array([index[_parent(order[k])] for k in idx])
                pidx = np.array([j * (self.dmax + 1) + order[k][j] for k, j in zip(idx, last, strict=True)])
                self.levels.append((int(idx[0]), int(idx[-1]) + 1, par, pidx, lev == 1))
        am, ar = np.zeros((len(cols), self.size)), np.zeros((len(cols), self.size))
        for j, col in enumerate(cols):
            for e, c in col.items():
                am[j, index[e]], ar[j, index[e]] = _mid_rad(c)
        exc = np.where(ar <= 2.0**-52 * np.abs(am), 0.0, ar)  # radii not within 2^-52 |c| (tiny coefficients)
        # sparse and single-threaded (scipy's CSR product accumulates row by row, covered by the same bound)
        self.am, self.aabs = sparse.csr_array(am), sparse.csr_array(np.abs(am))
        self.exc = sparse.csr_array(exc) if exc.any() else None
        self.colsum = 1.0 + 2.0 * (np.abs(am).sum(axis=1) + ar.sum(axis=1))[:, None]

    def table(self, lo, hi):
        """Interval values of every monomial over boxes ``lo, hi`` (nvars, N): two (size, N) arrays."""
        nb = lo.shape[1]
        lo = np.where(np.abs(lo) < self.snap, -self.snap, lo)  # widen: no endpoint is tiny, so no product
        hi = np.where(np.abs(hi) < self.snap, self.snap, hi)  # of the tree underflows (rel=True is valid)
        plo, phi = ipowers(lo, hi, self.dmax, rel=True)  # (nvars, N, dmax + 1)
        plo, phi = (np.moveaxis(x, 2, 1).reshape(-1, nb) for x in (plo, phi))
        tlo, thi = np.empty((self.size, nb)), np.empty((self.size, nb))
        tlo[0], thi[0] = 1.0, 1.0
        buf = np.empty((6, max([b - a for a, b, *_ in self.levels] + [1]), nb))
        for start, stop, par, pidx, first in self.levels:  # the rows of one level are contiguous
            olo, ohi = tlo[start:stop], thi[start:stop]
            if first:
                np.take(plo, pidx, axis=0, out=olo, mode="clip")
                np.take(phi, pidx, axis=0, out=ohi, mode="clip")
                continue
            alo, ahi, blo, bhi, p, q = buf[:, : stop - start]
            np.take(tlo, par, axis=0, out=alo, mode="clip")
            np.take(thi, par, axis=0, out=ahi, mode="clip")
            np.take(plo, pidx, axis=0, out=blo, mode="clip")
            np.take(phi, pidx, axis=0, out=bhi, mode="clip")
            np.multiply(alo, blo, out=olo)  # imul(..., rel=True) in preallocated buffers
            ohi[...] = olo
            for x, y in ((alo, bhi), (ahi, blo), (ahi, bhi)):
                np.multiply(x, y, out=p)
                np.minimum(olo, p, out=olo)
                np.maximum(ohi, p, out=ohi)
            for o, sign in ((olo, -_REL), (ohi, _REL)):
                np.abs(o, out=p)
                p *= sign
                o += p
        return tlo, thi

    def sums(self, tlo, thi):
        """Rigorous ``sum_alpha c_alpha [X^alpha]`` of every column: two (ncol, N) arrays.

        Midpoint-radius form ``c.m +- |c|.r`` with ``[lo, hi]`` inside ``m +- r`` (as tight as the endpoint form).
        The slack bounds the rounding of the two sparse products in any order (``gamma_k``, ``k = size``, any
        rounding mode, a factor 2 on top, which also covers the relative rounding of ``r``), the coefficient radii
        (``<= 2^-52 |c|``, the others separately) and underflow (``2^-1000 (1 + sum |c|)``). A polynomial without
        terms is exactly ``[0, 0]``.
        """
        k = self.size
        tm = 0.5 * (tlo + thi)
        y = np.maximum(thi - tm, tm - tlo) + np.abs(tm) * ((k + 2) * 2.0**-51)
        val, s = self.am @ tm, self.aabs @ y
        if self.exc is not None:
            s = s + self.exc @ (np.abs(tm) + y)
        rad = up(s * (1.0 + 4.0 * k * 2.0**-52) + 2.0**-1000 * self.colsum)
        return _finite(np.where(self.zero, 0.0, down(val - rad)), np.where(self.zero, 0.0, up(val + rad)))


def _side(a, q, zm):
    """Upper bound of ``max_{0 <= t <= zm} a t + q t^2`` (arrays; the vertex counts if it may lie inside)."""
    end = up(imul(a, a, zm, zm)[1] + imul(q, q, *imul(zm, zm, zm, zm))[1], True)
    inside = (q < 0) & (a > 0) & (a < -2.0 * q * zm * (1.0 + 2.0**-40) + 2.0**-1000)
    return np.maximum(np.maximum(end, 0.0), np.where(inside, up(up(a * a) / (-4.0 * q)), -_INF))


def _rsum(lo, hi):
    """Rigorous sums over the first axis of intervals (rows, N): float sums widened by ``4 gamma_k sum |.|``."""
    k = lo.shape[0]
    elo, ehi = (np.abs(x).sum(axis=0) * (k * 2.0**-50) for x in (lo, hi))
    return down(lo.sum(axis=0) - elo), up(hi.sum(axis=0) + ehi)


def _taylor2(clo, chi, glo, ghi, hlo, hhi, zlo, zhi):
    """Second-order form ``p(c) + g.z + z^T H(X) z / 2`` with ``g`` the gradient at the centre.

    ``H`` (rows ``(i, j)``, ``i <= j``) is enclosed over the box (Lagrange remainder); each
    ``g_i z_i + H_ii z_i^2 / 2`` is maximised exactly over its interval, the cross terms are bounded by intervals
    or folded into the diagonal (the tighter of the two bounds is kept).
    """
    n = glo.shape[0]
    pairs = [(i, j) for i in range(n) for j in range(i, n)]
    dg = np.array([k for k, (i, j) in enumerate(pairs) if i == j])
    cr = np.array([k for k, (i, j) in enumerate(pairs) if i != j], dtype=int)
    ci, cj = np.array([pairs[k][0] for k in cr], dtype=int), np.array([pairs[k][1] for k in cr], dtype=int)
    qh, ql = up(0.5 * hhi[dg]), up(-0.5 * hlo[dg])
    dhi = np.maximum(_side(ghi, qh, zhi), _side(-glo, qh, -zlo))
    dlo = -np.maximum(_side(-glo, ql, zhi), _side(ghi, ql, -zlo))
    xlo, xhi = imul(hlo[cr], hhi[cr], *imul(zlo[ci], zhi[ci], zlo[cj], zhi[cj]))
    lo, hi = _rsum(np.vstack([clo[None], dlo, xlo]), np.vstack([chi[None], dhi, xhi]))
    # second bound: |H_ij z_i z_j| <= |H_ij| (z_i^2 + z_j^2) / 2 folds the cross terms into the diagonal
    inc = (np.arange(n)[:, None] == ci[None]) | (np.arange(n)[:, None] == cj[None])
    off = up(up(inc @ np.maximum(np.abs(hlo[cr]), np.abs(hhi[cr]))) * (1.0 + n * 2.0**-50) * 0.5)
    qh, ql = up(qh + off, True), up(ql + off, True)
    fhi = np.maximum(_side(ghi, qh, zhi), _side(-glo, qh, -zlo))
    flo = -np.maximum(_side(-glo, ql, zhi), _side(ghi, ql, -zlo))
    lo2, hi2 = _rsum(np.vstack([clo[None], flo]), np.vstack([chi[None], fhi]))
    return _finite(np.maximum(lo, lo2), np.minimum(hi, hi2))


def _d(t, i):
    return {e[:i] + (e[i] - 1,) + e[i + 1 :]: c * e[i] for e, c in t.items() if e[i]}


class PolySet:
    """Polynomials with exact rational coefficients, compiled for rigorous enclosure over batches of boxes.

    Parameters
    ----------
    polys : sequence of mappings
        Polynomial ``j`` maps exponent tuples (``nvars`` non-negative ints) to exact coefficients
        (see :func:`as_fraction`).
    nvars : int
        Number of variables.
    second_order : sequence of int, optional
        Polynomials that also get the second-order Taylor form (their exact Hessian is compiled too).
    """

    def __init__(self, polys: Sequence[Mapping[tuple, object]], nvars: int, second_order: Sequence[int] = ()):
        self.nvars, self.m, self.second_order = int(nvars), len(polys), tuple(second_order)
        n, values = self.nvars, []
        for p in polys:
            terms = {}
            for e, c in p.items():
                e = tuple(int(k) for k in e)
                if len(e) != n or min(e, default=0) < 0:
                    raise ValueError(f"exponent {e} does not have {n} non-negative entries")
                terms[e] = terms.get(e, Fraction(0)) + as_fraction(c)
            values.append({e: c for e, c in terms.items() if c})
        grads = [_d(t, i) for t in values for i in range(n)]
        so = [values[j] for j in self.second_order]
        hess = [_d(_d(t, i), k) for t in so for i in range(n) for k in range(i, n)]
        self._box = _Tree(values + grads + hess, n)  # values, gradients and Hessians over boxes
        self._pt = _Tree(values + [_d(t, i) for t in so for i in range(n)], n)  # values (gradients) at centres
        self.size = self._box.size

    @np.errstate(all="ignore")
    def enclose(self, lo, hi, form: str = "both") -> Enclosure:
        """Rigorous enclosures over ``N`` boxes.

        Parameters
        ----------
        lo, hi : (N, nvars) array_like
            Box corners.
        form : {"both", "centred", "taylor2", "naive"}
            Range enclosure: the intersection of all forms (default), the mean-value form, the second-order
            form (for ``second_order`` polynomials, the mean-value form for the others), the natural form.

        Returns
        -------
        Enclosure
            Range and gradient enclosures of every polynomial over each box, and its value at the box centre.
        """
        lo, hi = np.atleast_2d(lo).astype(float), np.atleast_2d(hi).astype(float)
        nb, n, m = lo.shape[0], self.nvars, self.m
        c = np.minimum(np.maximum(0.5 * (lo + hi), lo), hi)
        blo, bhi = self._box.sums(*self._box.table(lo.T, hi.T))
        plo, phi = self._pt.sums(*self._pt.table(c.T, c.T))
        clo, chi = plo[:m], phi[:m]
        glo, ghi = blo[m : m + m * n].reshape(m, n, nb), bhi[m : m + m * n].reshape(m, n, nb)
        zlo, zhi = down(lo - c).T, up(hi - c).T
        xlo, xhi = imul(glo, ghi, zlo[None], zhi[None])  # (m, n, N): the mean-value terms
        mlo, mhi = _finite(
            *_rsum(np.vstack([clo[None], xlo.swapaxes(0, 1)]), np.vstack([chi[None], xhi.swapaxes(0, 1)]))
        )
        tlo, thi = mlo.copy(), mhi.copy()
        nh = n * (n + 1) // 2
        for s, j in enumerate(self.second_order):
            h = slice(m + m * n + s * nh, m + m * n + (s + 1) * nh)
            g = slice(m + s * n, m + (s + 1) * n)
            tlo[j], thi[j] = _taylor2(clo[j], chi[j], plo[g], phi[g], blo[h], bhi[h], zlo, zhi)
        forms = {"centred": (mlo, mhi), "naive": (blo[:m], bhi[:m]), "taylor2": (tlo, thi)}
        forms["both"] = (np.maximum(np.maximum(blo[:m], mlo), tlo), np.minimum(np.minimum(bhi[:m], mhi), thi))
        rlo, rhi = forms[form]  # KeyError for an unknown form
        return Enclosure(rlo.T, rhi.T, np.moveaxis(glo, 2, 0), np.moveaxis(ghi, 2, 0), c, clo.T, chi.T)


@dataclass(frozen=True)
class Search:
    """What a :func:`branch_and_bound` run proves: ``objective < 0`` (or ``<= 0``) on a region of a box.

    Attributes
    ----------
    polys : PolySet
    objective, strict : int, bool
        Index of the polynomial that must be negative (``strict``) or non-positive.
    region : tuple of int
        Polynomials ``g`` with ``g >= 0`` on the region; a box where some ``g < 0`` throughout is discarded.
    surface : int or None
        A polynomial that must vanish on the region (boxes where it has one sign are discarded).
    """

    polys: PolySet
    objective: int = 0
    strict: bool = True
    region: tuple[int, ...] = ()
    surface: int | None = None


@dataclass(frozen=True)
class BnBResult:
    """Outcome of :func:`branch_and_bound`.

    Attributes
    ----------
    status : {"proven", "counterexample", "unresolved"}
    boxes : int
    bound : float
        Upper bound of the objective over the proven boxes (``-inf`` if the region is empty).
    sampled : float
        Largest rigorous lower bound of the objective found at a point of the region (``-inf`` if none).
    box, point : (two (n,) ndarray), (n,) ndarray or None
        The counterexample's box and point, or the unresolved box with the largest objective at its centre.
    witness : {"point", "segment"} or None
        ``"point"``: the objective violates at ``point`` in the region. ``"segment"``: on the segment ``box`` the
        surface polynomial changes sign, the other region polynomials are ``>= 0`` and the objective violates.
    """

    status: str
    boxes: int
    bound: float
    sampled: float
    box: tuple | None = None
    point: np.ndarray | None = None
    witness: str | None = None


def _violates(value_lo, strict):
    return value_lo >= 0 if strict else value_lo > 0  # a rigorous lower bound of the objective violates


def _segment_witness(search: Search, lo, hi, y):
    """Project ``y`` onto the surface and try to prove a violating surface point on a short axis segment."""
    ps, s = search.polys, search.surface
    for _ in range(12):
        vlo, vhi = ps._box.sums(*ps._box.table(y[:, None], y[:, None]))  # value and gradient at y
        v = 0.5 * (vlo[:, 0] + vhi[:, 0])
        g, grad = v[s], v[ps.m + s * ps.nvars : ps.m + (s + 1) * ps.nvars]
        nrm = float(grad @ grad)
        if not (np.isfinite(g) and np.isfinite(nrm) and nrm > 0):
            return None
        y = np.clip(y - g * grad / nrm, lo, hi)
        if abs(g) <= 1e-14 * np.sqrt(nrm):
            break
    k = int(np.argmax(np.abs(grad)))
    delta = 1e-7 * max(1.0, abs(y[k]), hi[k] - lo[k])
    a, b = y.copy(), y.copy()
    a[k], b[k] = max(y[k] - delta, lo[k]), min(y[k] + delta, hi[k])
    ends = ps.enclose(np.array([a, b]), np.array([a, b]))
    (la, lb), (ha, hb) = ends.cval_lo[:, s], ends.cval_hi[:, s]
    if not (ha < 0 < lb or la > 0 > hb):  # no proven sign change of the surface polynomial
        return None
    seg = ps.enclose(a[None], b[None])
    if any(seg.lo[0, j] < 0 for j in search.region if j != s):
        return None
    return (a, b), y, float(seg.lo[0, search.objective])


@np.errstate(all="ignore")
def branch_and_bound(search: Search, lo, hi, max_boxes: int, batch: int | None = None, progress=None) -> BnBResult:
    """Prove ``objective < 0`` (``<= 0`` if not strict) on the region of the box ``[lo, hi]`` by bisection.

    Boxes are processed depth first in batches. A box is *proven* when the objective's upper bound satisfies the
    inequality, *discarded* when it provably misses the region, and split otherwise, at the midpoint of the
    coordinate with the largest normalised smear ``width_i |dp/dx_i|`` of the objective and of the undecided
    region polynomials (plus 1e-3 of the width, so no coordinate starves). The run stops at the first proven
    counterexample (see :class:`BnBResult`) or after ``max_boxes`` boxes.

    Parameters
    ----------
    search : Search
        The polynomials, the objective and its inequality, the region and the surface.
    lo, hi : (n,) array_like
        The root box (float64; a coordinate with ``lo == hi`` is never split).
    max_boxes : int
        Work cap: boxes enclosed at most.
    batch : int, optional
        Boxes per vectorised step (default: about 4e6 monomial entries per step).
    progress : callable, optional
        Called as ``progress(boxes_done, boxes_pending)`` after each batch.

    Returns
    -------
    BnBResult
        ``"proven"``, the first proven counterexample, or ``"unresolved"`` with an undecided box (see
        :class:`BnBResult`).

    Notes
    -----
    The loop is one function so that every decision the proof rests on (a box proven, discarded, or split into
    children that cover it exactly) can be audited in one place.
    """
    ps, obj, strict = search.polys, search.objective, search.strict
    region = list(search.region)
    batch = batch or int(np.clip(4_000_000 // max(ps.size, 1), 16, 8192))
    root_lo, root_hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    stack = [(root_lo[None].copy(), root_hi[None].copy())]
    boxes, bound, sampled = 0, -_INF, -_INF
    worst = (-_INF, None, None)  # objective value at the centre, box, centre
    while stack:
        blo, bhi = stack.pop()
        take = min(batch, blo.shape[0], max_boxes - boxes)
        if take <= 0:
            stack.append((blo, bhi))
            break
        if take < blo.shape[0]:
            stack.append((blo[take:], bhi[take:]))
            blo, bhi = blo[:take], bhi[:take]
        boxes += take
        enc = ps.enclose(blo, bhi)
        ohi = enc.hi[:, obj]
        proven = ohi < 0 if strict else ohi <= 0
        outside, inreg = np.zeros(take, dtype=bool), np.ones(take, dtype=bool)
        if region:
            outside |= np.any(enc.hi[:, region] < 0, axis=1)
            inreg &= np.all(enc.cval_lo[:, region] >= 0, axis=1)
        if search.surface is not None:
            outside |= (enc.lo[:, search.surface] > 0) | (enc.hi[:, search.surface] < 0)
        done = proven & ~outside
        if done.any():
            bound = max(bound, float(ohi[done].max()))
        todo = ~proven & ~outside
        cv = enc.cval_lo[:, obj]
        if search.surface is None:
            ok = inreg & ~outside
            if ok.any():
                sampled = max(sampled, float(cv[ok].max()))
            hit = np.flatnonzero(todo & inreg & _violates(cv, strict))
            if hit.size:
                h = hit[np.argmax(cv[hit])]
                return BnBResult("counterexample", boxes, bound, sampled, (blo[h], bhi[h]), enc.centre[h], "point")
        if progress:
            progress(boxes, sum(x[0].shape[0] for x in stack) + 2 * int(todo.sum()))
        if not todo.any():
            continue
        idx = np.flatnonzero(todo)
        if search.surface is None:  # the undecided box with the largest objective at its centre in the region
            sel = idx[inreg[idx]] if inreg[idx].any() else idx
            cand = sel[np.argmax(cv[sel])]
            key, point = float(cv[cand]), enc.centre[cand].copy()
        else:  # surface points from the three most suspicious centres
            cmid = 0.5 * (enc.cval_lo[idx, obj] + enc.cval_hi[idx, obj])
            top = idx[np.argsort(-np.where(np.isfinite(cmid), cmid, -_INF), kind="stable")[:3]]
            cand, key, point = top[0], -_INF, enc.centre[top[0]].copy()
            for t in top:
                wit = _segment_witness(search, blo[t], bhi[t], enc.centre[t])
                if wit is None:
                    continue
                seg, y, value = wit
                if _violates(value, strict):
                    return BnBResult("counterexample", boxes, bound, max(sampled, value), seg, y, "segment")
                sampled = max(sampled, value)
                if value > key:
                    cand, key, point = t, value, y
        if worst[1] is None or key > worst[0]:
            worst = (key, (blo[cand].copy(), bhi[cand].copy()), point)
        width = bhi[idx] - blo[idx]
        relevant = np.zeros((idx.size, ps.m), dtype=bool)
        relevant[:, obj] = True
        for j in region + ([search.surface] if search.surface is not None else []):
            relevant[:, j] |= (enc.lo[idx, j] < 0) & (enc.hi[idx, j] > 0)
        gmag = np.maximum(np.abs(enc.grad_lo[idx]), np.abs(enc.grad_hi[idx]))
        smear = np.where(np.isfinite(gmag), gmag, 0.0) * width[:, None, :]
        tot = smear.sum(axis=2, keepdims=True)
        smear = np.where(tot > 0, smear / np.where(tot > 0, tot, 1.0), 0.0)
        wmax = width.max(axis=1, keepdims=True)
        score = (smear * relevant[:, :, None]).sum(axis=1) + 1e-3 * width / np.where(wmax > 0, wmax, 1.0)
        a, b = blo[idx, :], bhi[idx, :]
        mids = 0.5 * (a + b)  # the children [a, mid], [mid, b] cover the box exactly
        splittable = (mids > a) & (mids < b)
        if not splittable.any(axis=1).all():  # a box too small to split: give up on it
            k = np.flatnonzero(~splittable.any(axis=1))[0]
            return BnBResult("unresolved", boxes, bound, sampled, (a[k], b[k]), 0.5 * (a[k] + b[k]))
        dim, rows = np.argmax(np.where(splittable, score, -1.0), axis=1), np.arange(idx.size)
        mid = mids[rows, dim]
        left_hi, right_lo = b.copy(), a.copy()
        left_hi[rows, dim], right_lo[rows, dim] = mid, mid
        stack.append((np.vstack([a, right_lo]), np.vstack([left_hi, b])))
    if not stack:
        return BnBResult("proven", boxes, bound, sampled)
    _, box, point = worst
    if box is None:
        box, point = (stack[-1][0][0], stack[-1][1][0]), 0.5 * (stack[-1][0][0] + stack[-1][1][0])
    return BnBResult("unresolved", boxes, bound, sampled, box, point)
