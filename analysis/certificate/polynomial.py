"""Sparse multivariate polynomials with float coefficients: arithmetic, evaluation and the JSON encoding.

A :class:`Polynomial` in ``n`` variables is a map from exponent tuples to coefficients. It is the currency
between the rates system (:mod:`analysis.certificate.system`), the sum-of-squares search
(:mod:`analysis.certificate.sos`) and the certificate file (docs/certificate.md), where a polynomial is a
list of monomials ``{"exponents": [e_1, ..., e_n], "coefficient": c}``.

The rigorous checker (:mod:`analysis.certificate.verify`) reads the file with its own code and exact
arithmetic; nothing here needs to be exact.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping

import numpy as np

from relaxhover.errors import InputError

__all__ = ["Polynomial", "monomials"]


def monomials(n_vars: int, max_degree: int, min_degree: int = 0) -> list[tuple[int, ...]]:
    """Exponent tuples of all monomials in ``n_vars`` variables with degree in ``[min_degree, max_degree]``.

    Sorted by degree, then reverse-lexicographically (``x1`` before ``x2`` at equal degree).

    Parameters
    ----------
    n_vars : int
        Number of variables.
    max_degree : int
        Highest total degree.
    min_degree : int, default 0
        Lowest total degree.

    Returns
    -------
    list of tuple of int
        One exponent tuple (``n_vars`` entries) per monomial.
    """
    out = []
    for deg in range(int(min_degree), int(max_degree) + 1):
        for combo in itertools.combinations_with_replacement(range(n_vars), deg):
            e = [0] * n_vars
            for i in combo:
                e[i] += 1
            out.append(tuple(e))
    return out


class Polynomial:
    """A polynomial ``sum_a c_a y^a`` in ``n_vars`` variables (float coefficients).

    Parameters
    ----------
    n_vars : int
        Number of variables.
    terms : mapping exponent tuple -> float, optional
        Coefficients; zero coefficients are dropped.
    """

    __slots__ = ("n_vars", "terms")

    def __init__(self, n_vars: int, terms: Mapping | None = None):
        self.n_vars = int(n_vars)
        self.terms: dict[tuple[int, ...], float] = {}
        for e, c in dict(terms or {}).items():
            e = tuple(int(v) for v in e)
            if len(e) != self.n_vars or any(v < 0 for v in e):
                raise ValueError(f"exponent {e} does not fit {self.n_vars} variables")
            c = float(c)
            if c != 0.0:
                self.terms[e] = self.terms.get(e, 0.0) + c

    # ------------------------------------------------------------------ construction
    @classmethod
    def constant(cls, n_vars: int, value: float) -> Polynomial:
        """Return the constant polynomial ``value``.

        Parameters
        ----------
        n_vars : int
            Number of variables.
        value : float
            The constant.

        Returns
        -------
        Polynomial
        """
        return cls(n_vars, {(0,) * n_vars: value})

    @classmethod
    def variable(cls, n_vars: int, i: int) -> Polynomial:
        """Return the polynomial ``y_i`` (0-based ``i``).

        Parameters
        ----------
        n_vars : int
            Number of variables.
        i : int
            Index of the variable, 0-based.

        Returns
        -------
        Polynomial
        """
        e = [0] * n_vars
        e[i] = 1
        return cls(n_vars, {tuple(e): 1.0})

    @classmethod
    def from_arrays(cls, exponents, coefficients) -> Polynomial:
        """From an ``(m, n)`` integer array of exponents and ``m`` coefficients.

        Parameters
        ----------
        exponents : (m, n) array_like of int
            One exponent row per monomial; ``n`` is the number of variables.
        coefficients : (m,) array_like of float
            One coefficient per row (the coefficients of repeated rows add up; zero coefficients are skipped).

        Returns
        -------
        Polynomial
        """
        exps = np.asarray(exponents, dtype=int)
        coefs = np.asarray(coefficients, dtype=float).ravel()
        if exps.ndim != 2 or exps.shape[0] != coefs.size:
            raise ValueError("exponents must be (m, n) with one coefficient per row")
        out = cls(exps.shape[1])
        for e, c in zip(map(tuple, exps), coefs, strict=True):
            if c != 0.0:
                out.terms[e] = out.terms.get(e, 0.0) + float(c)
        return out

    @classmethod
    def from_json(cls, items, n_vars: int) -> Polynomial:
        """Decode the file form (a list of ``{"exponents", "coefficient"}``); InputError on a bad entry.

        Parameters
        ----------
        items : list of dict
            Monomials ``{"exponents": [e_1, ..., e_n], "coefficient": c}`` (docs/certificate.md).
        n_vars : int
            Number of variables ``n``.

        Returns
        -------
        Polynomial
        """
        if not isinstance(items, list):
            raise InputError("polynomial: expected a list of monomials")
        out = cls(n_vars)
        for it in items:
            try:
                e = tuple(int(v) for v in it["exponents"])
                c = float(it["coefficient"])
            except (KeyError, TypeError, ValueError):
                raise InputError(f"polynomial: bad monomial {it!r}") from None
            if len(e) != n_vars or any(v < 0 for v in e) or not np.isfinite(c):
                raise InputError(f"polynomial: bad monomial {it!r} for {n_vars} variables")
            out.terms[e] = out.terms.get(e, 0.0) + c
        return out

    def to_json(self) -> list[dict]:
        """Encode in the file form, monomials sorted by degree then exponents."""
        keys = sorted(self.terms, key=lambda e: (sum(e), tuple(-v for v in e)))
        return [{"exponents": list(e), "coefficient": float(self.terms[e])} for e in keys]

    # ------------------------------------------------------------------ properties
    @property
    def degree(self) -> int:
        """Total degree (-1 for the zero polynomial)."""
        return max((sum(e) for e in self.terms), default=-1)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """``(exponents (m, n), coefficients (m,))``."""
        if not self.terms:
            return np.zeros((0, self.n_vars), dtype=int), np.zeros(0)
        keys = list(self.terms)
        return np.array(keys, dtype=int), np.array([self.terms[k] for k in keys])

    def max_abs_coefficient(self) -> float:
        """Largest absolute coefficient (0 for the zero polynomial)."""
        return max((abs(c) for c in self.terms.values()), default=0.0)

    # ------------------------------------------------------------------ arithmetic
    def _check(self, other: Polynomial):
        if other.n_vars != self.n_vars:
            raise ValueError("polynomials in different numbers of variables")

    def __add__(self, other):
        """Sum with a polynomial or a number."""
        if not isinstance(other, Polynomial):
            other = Polynomial.constant(self.n_vars, float(other))
        self._check(other)
        out = Polynomial(self.n_vars, self.terms)
        for e, c in other.terms.items():
            out.terms[e] = out.terms.get(e, 0.0) + c
        out.terms = {e: c for e, c in out.terms.items() if c != 0.0}
        return out

    __radd__ = __add__

    def __neg__(self):
        """Negation."""
        return Polynomial(self.n_vars, {e: -c for e, c in self.terms.items()})

    def __sub__(self, other):
        """Difference with a polynomial or a number."""
        return self + (-other if isinstance(other, Polynomial) else -float(other))

    def __rsub__(self, other):
        """``other - self`` for a number ``other``."""
        return (-self) + other

    def __mul__(self, other):
        """Product with a polynomial or a number."""
        if not isinstance(other, Polynomial):
            v = float(other)
            return Polynomial(self.n_vars, {e: c * v for e, c in self.terms.items()})
        self._check(other)
        out: dict = {}
        for e1, c1 in self.terms.items():
            for e2, c2 in other.terms.items():
                e = tuple(a + b for a, b in zip(e1, e2, strict=True))
                out[e] = out.get(e, 0.0) + c1 * c2
        return Polynomial(self.n_vars, out)

    __rmul__ = __mul__

    def diff(self, i: int) -> Polynomial:
        """Partial derivative with respect to ``y_i``."""
        out = {}
        for e, c in self.terms.items():
            if e[i]:
                e2 = list(e)
                e2[i] -= 1
                out[tuple(e2)] = c * e[i]
        return Polynomial(self.n_vars, out)

    def gradient(self) -> list[Polynomial]:
        """All partial derivatives."""
        return [self.diff(i) for i in range(self.n_vars)]

    def scale_variables(self, factors) -> Polynomial:
        """Return ``p(factors * z)`` as a polynomial in ``z`` (substitution ``y_i = factors_i z_i``)."""
        f = np.asarray(factors, dtype=float)
        return Polynomial(self.n_vars, {e: c * float(np.prod(f ** np.array(e))) for e, c in self.terms.items()})

    def lie_derivative(self, field: list[Polynomial]) -> Polynomial:
        """``grad p . field`` for a polynomial vector field (one polynomial per variable)."""
        out = Polynomial(self.n_vars)
        for i, fi in enumerate(field):
            if fi.terms:
                out = out + self.diff(i) * fi
        return out

    # ------------------------------------------------------------------ evaluation
    def __call__(self, y) -> np.ndarray:
        """Evaluate at points ``y`` (shape ``(n,)`` or ``(N, n)``); returns a float or ``(N,)``."""
        y = np.asarray(y, dtype=float)
        single = y.ndim == 1
        pts = np.atleast_2d(y)
        exps, coefs = self.arrays()
        if coefs.size == 0:
            val = np.zeros(pts.shape[0])
        else:
            val = np.prod(pts[:, None, :] ** exps[None, :, :], axis=2) @ coefs
        return float(val[0]) if single else val

    def __repr__(self) -> str:
        """Short description."""
        return f"Polynomial(n_vars={self.n_vars}, terms={len(self.terms)}, degree={self.degree})"
