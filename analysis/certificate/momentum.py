"""Angular-momentum coordinates of the rates subsystem and the momentum-funnel domain.

In the product's scaled state ``y = x / scale`` (:class:`analysis.certificate.system.RateSystem`: ``p, q, r``,
``w_1 .. w_n``) the duty ``u`` enters the rates through the motor's reaction torque. The *total* angular momentum
in body axes, ``L = I Omega + h e_z`` with ``h = sum_i s_i J_i w_i`` (spin senses ``s_i``, effective rotor
inertias ``J_i``: the bell's alone for a rotor that lost its propeller), does not see it: the motor torque is
internal, so ``L_dot = M(w) - Gamma Omega - Omega x L + (sigma + 1) Omega x h e_z`` and ``u`` enters only the
working rotor's speed equation. The coordinates ``z = A y + b`` are::

    l    = L / R                      (R: the radius of an invariant momentum ball, N m s)
    v    = w_j / w_c - 1              (working rotor j, w_c half the top of its speed range: v in [-1, 1])
    s_i  = w_i / top_i                (failed rotors, in [0, 1])

ordered ``l_1, l_2, l_3, v, s_i`` (failed rotors by motor number). The dynamics are **not** re-derived: ``z_dot =
A (F(y) + u G(y))`` with ``y = A^-1 (z - b)`` is an affine substitution of the product's polynomials
(:func:`substitute_affine`). :func:`momentum_coordinates` checks that the input then enters only the row of ``v``
(entries of the other rows are rounding: below :data:`INPUT_TOLERANCE` of the largest, and dropped) and drops
coefficients of ``F_z`` below :data:`DROP_TOLERANCE` of the largest in their row (rounding of cancelled terms).

The domain: with the failed rotors at rest ``d/dt |L|^2 / 2 = L . M - L . Gamma Omega (+ the paper sign's term)``
is affine in ``|L|`` along each ray, so the smallest invariant ball radius is a maximum of a ratio over directions
and working-rotor speeds (:func:`ball_radius`, sampled and refined). While the failed rotors still spin, the
*funnel* ``g = 1 - |l|^2 - K sum_i s_i >= 0`` (the ball once they have stopped, smaller while they spin) contains
the start; it is invariant when their decay outweighs their moments on its face (:func:`funnel_margin`, a
sum-of-squares proof with a margin, rechecked rigorously by the certificate checker).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .polynomial import Polynomial
from .system import Domain, RateSystem

__all__ = [
    "INPUT_TOLERANCE",
    "DROP_TOLERANCE",
    "substitute_affine",
    "MomentumCoordinates",
    "momentum_coordinates",
    "ball_radius",
    "funnel_polynomial",
    "box_polynomials",
    "funnel_margin",
    "funnel_domain",
    "tube_polynomials",
]

#: Relative size (to the largest input entry) below which an input entry outside the working rotor's row is rounding.
INPUT_TOLERANCE = 1e-9
#: Relative size (to the row's largest coefficient) below which a drift coefficient is rounding and dropped.
DROP_TOLERANCE = 1e-12


def substitute_affine(p: Polynomial, matrix, offset, tolerance: float = 0.0) -> Polynomial:
    """Return ``p(matrix @ x + offset)`` as a polynomial in ``x``.

    Parameters
    ----------
    p : Polynomial
        In ``matrix.shape[0]`` variables.
    matrix : (m, k) array
        The linear part of the substitution: old variable ``i`` is ``matrix[i] @ x + offset[i]``.
    offset : (m,) array
        Its constant part.
    tolerance : float, default 0
        Coefficients below ``tolerance`` times the largest one are dropped (relative).

    Returns
    -------
    Polynomial
        In ``k`` variables.
    """
    mat, off = np.asarray(matrix, dtype=float), np.asarray(offset, dtype=float)
    m, k = mat.shape
    if p.n_vars != m:
        raise ValueError(f"the polynomial has {p.n_vars} variables, the substitution {m}")
    linear = []
    for i in range(m):
        terms = {(0,) * k: off[i]}
        for j in np.flatnonzero(mat[i]):
            e = [0] * k
            e[j] = 1
            terms[tuple(e)] = mat[i, j]
        linear.append(Polynomial(k, terms))
    memo = {(0,) * m: Polynomial.constant(k, 1.0)}

    def power_product(e):
        if e not in memo:
            i = max(idx for idx, v in enumerate(e) if v)
            prev = list(e)
            prev[i] -= 1
            memo[e] = power_product(tuple(prev)) * linear[i]
        return memo[e]

    out: dict = {}
    for e in sorted(p.terms, key=sum):
        c = p.terms[e]
        for f, v in power_product(e).terms.items():
            out[f] = out.get(f, 0.0) + c * v
    top = max((abs(v) for v in out.values()), default=0.0)
    return Polynomial(k, {f: v for f, v in out.items() if abs(v) > tolerance * top})


def _prune(p: Polynomial, tolerance: float) -> tuple[Polynomial, float]:
    """Drop coefficients below ``tolerance`` of the largest; return the polynomial and the largest dropped ratio."""
    top = p.max_abs_coefficient()
    keep = {e: c for e, c in p.terms.items() if abs(c) > tolerance * top}
    dropped = max((abs(c) / top for e, c in p.terms.items() if e not in keep), default=0.0)
    return Polynomial(p.n_vars, keep), dropped


@dataclasses.dataclass(frozen=True, eq=False)
class MomentumCoordinates:
    """The coordinates ``z = A y + b`` of the module docstring and the dynamics in them.

    Attributes
    ----------
    system : RateSystem
    names : tuple of str
        ``l1, l2, l3, v<j>, s<i>..`` (1-based motor numbers).
    matrix, offset : ndarray
        ``A`` ``(n, n)`` and ``b`` ``(n,)``.
    order : tuple of int
        The y-index of each z-variable's rotor (``-1`` for the momenta).
    radius : float
        ``R``, N m s.
    tops : (n_rotors,) ndarray
        Top of each rotor's speed range, rad/s (the working rotor's ``2 w_c``).
    inertia_rotor : (n_rotors,) ndarray
        Effective rotor inertias ``J_i``, kg m^2.
    drift, input : list of Polynomial
        ``F_z`` and ``G_z`` (1/s): ``z_dot = F_z(z) + u G_z(z)``.
    dropped : dict
        The largest dropped relative entries: ``{"input": .., "drift": ..}``.
    """

    system: RateSystem
    names: tuple
    matrix: np.ndarray
    offset: np.ndarray
    order: tuple
    radius: float
    tops: np.ndarray
    inertia_rotor: np.ndarray
    drift: list
    input: list
    dropped: dict

    @property
    def n(self) -> int:
        """Number of variables."""
        return len(self.names)

    @property
    def failed_slots(self) -> tuple:
        """Indices of the failed rotors' ``s_i`` in ``z``."""
        return tuple(range(4, self.n))

    def to_z(self, y) -> np.ndarray:
        """Scaled states ``y`` ``(N, n)`` to ``z``."""
        return np.atleast_2d(np.asarray(y, dtype=float)) @ self.matrix.T + self.offset

    def to_y(self, z) -> np.ndarray:
        """``z`` ``(N, n)`` to the scaled states ``y``."""
        return np.linalg.solve(self.matrix, (np.atleast_2d(np.asarray(z, dtype=float)) - self.offset).T).T

    def poly_to_y(self, p: Polynomial, tolerance: float = 1e-14) -> Polynomial:
        """Return a polynomial in ``z`` as one in ``y`` (coefficients below ``tolerance`` of the largest dropped).

        Parameters
        ----------
        p : Polynomial
            In the ``n`` variables ``z``.
        tolerance : float, default 1e-14
            Relative size (to the largest coefficient) below which a coefficient of the result is dropped.

        Returns
        -------
        Polynomial
            ``p(A y + b)`` in the scaled state ``y``.
        """
        return substitute_affine(p, self.matrix, self.offset, tolerance)

    def poly_to_z(self, p: Polynomial, tolerance: float = 1e-14) -> Polynomial:
        """Return a polynomial in ``y`` as one in ``z``.

        Parameters
        ----------
        p : Polynomial
            In the scaled state ``y`` (``n`` variables).
        tolerance : float, default 1e-14
            Relative size (to the largest coefficient) below which a coefficient of the result is dropped.

        Returns
        -------
        Polynomial
            ``p(A^-1 (z - b))`` in ``z``.
        """
        inv = np.linalg.inv(self.matrix)
        return substitute_affine(p, inv, -inv @ self.offset, tolerance)

    def field(self, u: float) -> list:
        """``F_z + u G_z``."""
        return [f + g * float(u) for f, g in zip(self.drift, self.input, strict=True)]

    def reduced(self, p: Polynomial) -> Polynomial:
        """``p`` with the failed rotors at rest (``s = 0``), in the four variables ``l, v``."""
        return Polynomial(4, {e[:4]: c for e, c in p.terms.items() if not any(e[4:])})

    def lifted(self, p: Polynomial) -> Polynomial:
        """Return a polynomial in ``l, v`` as one in all of ``z`` (independent of ``s``)."""
        pad = (0,) * (self.n - 4)
        return Polynomial(self.n, {e + pad: c for e, c in p.terms.items()})


def _effective_inertia(system: RateSystem) -> np.ndarray:
    rot = system.vehicle.rotors
    j = np.array(rot.inertia, dtype=float)
    if system.failure_mode == "prop-loss":
        for m in system.failed:
            j[m - 1] = float(rot.bell_inertia[m - 1])
    return j


def momentum_coordinates(system: RateSystem, radius: float, tops) -> MomentumCoordinates:
    """Build the coordinates of the module docstring by affine substitution of ``system``'s polynomials.

    Parameters
    ----------
    system : RateSystem
        The rates subsystem whose polynomials are substituted.
    radius : float
        ``R``, N m s.
    tops : (n_rotors,) array
        Tops of the rotor speed ranges, rad/s (e.g. the bounding box of the energy domain).

    Returns
    -------
    MomentumCoordinates

    Raises
    ------
    ValueError
        The input enters a row other than the working rotor's by more than :data:`INPUT_TOLERANCE` (the
        coordinates do not separate it: e.g. an inconsistent rotor inertia).
    """
    j = system.working - 1
    failed = [m - 1 for m in system.failed]
    tops = np.asarray(tops, dtype=float)
    scale = np.asarray(system.scale, dtype=float)
    inertia = np.asarray(system.vehicle.inertia, dtype=float)
    spin = np.asarray(system.vehicle.rotors.spin, dtype=float)
    jr = _effective_inertia(system)
    n = system.n
    a = np.zeros((n, n))
    b = np.zeros(n)
    a[:3, :3] = inertia * scale[None, :3] / radius
    a[2, 3:] = spin * jr * scale[3:] / radius
    wc = 0.5 * tops[j]
    a[3, 3 + j] = scale[3 + j] / wc
    b[3] = -1.0
    for k, i in enumerate(failed):
        a[4 + k, 3 + i] = scale[3 + i] / tops[i]
    inv = np.linalg.inv(a)
    y_of_z = (inv, -inv @ b)
    fz_y = [sum((f * a[r, c] for c, f in enumerate(system.drift) if a[r, c]), Polynomial(n)) for r in range(n)]
    gz_y = [sum((g * a[r, c] for c, g in enumerate(system.input) if a[r, c]), Polynomial(n)) for r in range(n)]
    drift = [substitute_affine(p, *y_of_z) for p in fz_y]
    inp = [substitute_affine(p, *y_of_z) for p in gz_y]
    top_g = max(p.max_abs_coefficient() for p in inp)
    stray = max((inp[r].max_abs_coefficient() for r in range(n) if r != 3), default=0.0) / top_g
    if stray > INPUT_TOLERANCE:
        raise ValueError(f"the duty enters the momentum or failed-rotor rows (relative size {stray:.3g})")
    inp = [p if r == 3 else Polynomial(n) for r, p in enumerate(inp)]
    pruned = [_prune(p, DROP_TOLERANCE) for p in drift]
    names = ("l1", "l2", "l3", f"v{j + 1}", *[f"s{i + 1}" for i in failed])
    return MomentumCoordinates(
        system=system,
        names=names,
        matrix=a,
        offset=b,
        order=(-1, -1, -1, 3 + j, *[3 + i for i in failed]),
        radius=float(radius),
        tops=tops,
        inertia_rotor=jr,
        drift=[p for p, _ in pruned],
        input=inp,
        dropped={"input": float(stray), "drift": float(max(d for _, d in pruned))},
    )


def _fibonacci_sphere(count: int) -> np.ndarray:
    k = np.arange(count) + 0.5
    phi = np.arccos(1 - 2 * k / count)
    theta = np.pi * (1 + 5**0.5) * k
    return np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], axis=1)


def ball_radius(unit: MomentumCoordinates, directions: int = 4000, speeds: int = 41) -> float:
    """Smallest radius ``R`` (N m s) of a momentum ball that is invariant with the failed rotors at rest.

    ``unit`` are coordinates with ``radius = 1`` (``l = L`` in N m s). Along a ray ``L = R d`` the radial rate
    ``d . L_dot`` is ``R a(d, v) + c(d, v)`` (the gyroscopic term ``Omega x L`` has no radial part); the ball is
    invariant when ``a < 0`` and ``R > c / (-a)`` for every direction and working-rotor speed. The ratio is
    maximised on a Fibonacci sphere times a speed grid and refined by a local search; ``inf`` if some ``a >= 0``.

    Parameters
    ----------
    unit : MomentumCoordinates
        Coordinates with ``radius = 1`` (from :func:`momentum_coordinates`).
    directions : int, default 4000
        Points of the Fibonacci sphere of momentum directions (body axes).
    speeds : int, default 41
        Grid points of the working rotor's scaled speed ``v`` in ``[-1, 1]``.

    Returns
    -------
    float
        ``R``, N m s (``inf`` if no ball is invariant).
    """
    from scipy.optimize import minimize

    lrows = [unit.reduced(p) for p in unit.drift[:3]]

    def radial(radius, d, v):
        pts = np.concatenate([radius * d, v[:, None]], axis=1)
        return sum(d[:, k] * lrows[k](pts) for k in range(3))

    d = np.repeat(_fibonacci_sphere(directions), speeds, axis=0)
    v = np.tile(np.linspace(-1.0, 1.0, speeds), directions)
    c = radial(0.0, d, v)
    a = radial(1.0, d, v) - c
    if np.max(a) >= 0:
        return float("inf")
    ratio = c / -a

    def neg_ratio(x):
        th, ph, vv = x
        dd = np.array([[np.cos(th) * np.sin(ph), np.sin(th) * np.sin(ph), np.cos(ph)]])
        vv = np.array([np.clip(vv, -1.0, 1.0)])
        c0 = radial(0.0, dd, vv)[0]
        a0 = radial(1.0, dd, vv)[0] - c0
        return c0 / a0 if a0 < 0 else 1e9

    best = float(np.max(ratio))
    for k in np.argsort(-ratio)[:5]:
        dk = d[k]
        x0 = [np.arctan2(dk[1], dk[0]), np.arccos(np.clip(dk[2], -1, 1)), v[k]]
        res = minimize(neg_ratio, x0, method="Nelder-Mead", options={"xatol": 1e-9, "fatol": 1e-12, "maxiter": 2000})
        best = max(best, -float(res.fun))
    return best


def funnel_polynomial(coords: MomentumCoordinates, gain: float) -> Polynomial:
    """``g = 1 - |l|^2 - gain sum_i s_i`` in ``z``.

    Parameters
    ----------
    coords : MomentumCoordinates
        The coordinates ``z``.
    gain : float
        ``K``, dimensionless: how far the funnel shrinks per unit of summed scaled failed-rotor speed.

    Returns
    -------
    Polynomial
        ``g`` in ``z`` (``g >= 0`` inside the funnel).
    """
    n = coords.n
    terms = {(0,) * n: 1.0}
    for i in range(3):
        e = [0] * n
        e[i] = 2
        terms[tuple(e)] = -1.0
    for i in coords.failed_slots:
        e = [0] * n
        e[i] = 1
        terms[tuple(e)] = -float(gain)
    return Polynomial(n, terms)


def box_polynomials(coords: MomentumCoordinates) -> list:
    """``1 - v^2`` and ``s_i (1 - s_i)``: the rotor ranges of the box as polynomials in ``z``."""
    n = coords.n
    out = [Polynomial.constant(n, 1.0) - Polynomial.variable(n, 3) * Polynomial.variable(n, 3)]
    for i in coords.failed_slots:
        s = Polynomial.variable(n, i)
        out.append(s - s * s)
    return out


def funnel_margin(coords: MomentumCoordinates, g: Polynomial, duties) -> float:
    """Return the sum-of-squares margin of the funnel face.

    The margin is the largest ``eps`` with, for both end duties,
    ``grad g . (F_z + u G_z) - eps - tau_u g - sum_k lambda_uk b_k`` a sum of squares (``tau_u`` free of degree 2,
    ``lambda_uk`` sums of squares, ``b_k`` the rotor ranges): then ``g_dot >= eps > 0`` where ``g = 0`` in the box.
    Returns ``-inf`` when the program fails.

    Parameters
    ----------
    coords : MomentumCoordinates
        The coordinates ``z`` and the dynamics in them.
    g : Polynomial
        The funnel polynomial in ``z`` (:func:`funnel_polynomial`).
    duties : sequence of float
        The end duties (dimensionless), e.g. ``(duty_min, duty_max)``.

    Returns
    -------
    float
        ``eps`` in 1/s (the rate of ``g``, which is dimensionless; capped at 10), or ``-inf``.
    """
    import cvxpy as cp

    from .sosprog import Basis, gram_matrix, multiplication_matrix

    n = coords.n
    lie = [g.lie_derivative(coords.field(u)) for u in duties]
    deg = max(p.degree for p in lie)
    deg += deg % 2
    basis, half = Basis(n, deg), Basis(n, deg // 2)
    tau_basis, lam_basis, lam_half = Basis(n, deg - 2), Basis(n, deg - 2), Basis(n, (deg - 2) // 2)
    gram, lam_gram = gram_matrix(half, basis), gram_matrix(lam_half, lam_basis)
    one = basis.coefficients(Polynomial.constant(n, 1.0))
    eps = cp.Variable()
    cons = [eps <= 10.0]
    for p in lie:
        expr = (
            basis.coefficients(p) - eps * one - multiplication_matrix(g, tau_basis, basis) @ cp.Variable(len(tau_basis))
        )
        for bk in box_polynomials(coords):
            q = cp.Variable((len(lam_half),) * 2, PSD=True)
            expr = expr - multiplication_matrix(bk, lam_basis, basis) @ (lam_gram @ cp.vec(q, order="F"))
        q0 = cp.Variable((len(half),) * 2, PSD=True)
        cons.append(expr == gram @ cp.vec(q0, order="F"))
    prob = cp.Problem(cp.Maximize(eps), cons)
    try:
        prob.solve(solver="CLARABEL", max_iter=300)
    except cp.error.SolverError:
        return float("-inf")
    ok = str(prob.status).startswith("optimal") and eps.value is not None
    return float(eps.value) if ok else float("-inf")


def _own_row(coords: MomentumCoordinates, slot: int):
    """Coefficients by power of a failed rotor's speed equation if it depends on its own speed only, else None."""
    if coords.input[slot].terms:
        return None
    row = {}
    for e, c in coords.drift[slot].terms.items():
        if any(e[k] for k in range(coords.n) if k != slot):
            return None
        row[e[slot]] = c
    return row


def _same_row(a: dict, b: dict) -> bool:
    """Equal coefficients up to the rounding of the substitution (the checker proves the tubes exactly)."""
    if a.keys() != b.keys():
        return False
    return all(abs(a[k] - b[k]) <= 1e-12 * max(abs(a[k]), abs(b[k])) for k in a)


def tube_polynomials(coords: MomentumCoordinates, z0, width: float) -> tuple[list, list]:
    """Tubes ``width^2 - (s_i - s_j)^2 >= 0`` between failed rotors that spin down identically.

    Two failed rotors whose scaled speed equations are the same polynomial of their own speed and that start at
    the same scaled speed keep equal speeds for all time (uniqueness of solutions). The tube around that
    diagonal is forward invariant: on its face ``d/dt (s_i - s_j)^2 = 2 (s_i - s_j) (phi(s_i) - phi(s_j))``, which
    is negative where ``phi`` decreases (braking and drag), so the tube's polynomial grows. The checker proves it
    like every other face. Consecutive rotors of a group are paired (``|s_i - s_k| <= 2 width`` follows).

    Parameters
    ----------
    coords : MomentumCoordinates
        The coordinates ``z`` and the dynamics in them.
    z0 : (n,) array
        The start in ``z``.
    width : float
        ``width`` in scaled speed (fraction of the top of the range).

    Returns
    -------
    polynomials : list of Polynomial
        The tubes in ``z``.
    pairs : list of tuple of int
        The 1-based motor numbers of each tube.
    """
    n = coords.n
    slots = list(coords.failed_slots)
    motors = [m for m in coords.system.failed]
    rows = {k: _own_row(coords, k) for k in slots}
    polys, pairs, used = [], [], set()
    for a, ka in enumerate(slots):
        if rows[ka] is None:
            continue
        for b in range(a + 1, len(slots)):
            kb = slots[b]
            if kb in used or rows[kb] is None or not _same_row(rows[ka], rows[kb]) or abs(z0[ka] - z0[kb]) > 1e-12:
                continue
            d = Polynomial.variable(n, ka) - Polynomial.variable(n, kb)
            polys.append(Polynomial.constant(n, width**2) - d * d)
            pairs.append((motors[a], motors[b]))
            used.add(kb)
            break
    return polys, pairs


def funnel_domain(
    coords: MomentumCoordinates, g: Polynomial, gain: float, box_margin: float = 0.05, tubes=(), tube_pairs=()
) -> Domain:
    """Return the funnel as an :class:`analysis.certificate.system.Domain` in ``y`` with an SI bounding box.

    The rates box contains the projection of the funnel (within the ball ``|L| <= R``) with a relative margin
    ``box_margin``, so its faces miss the domain; the rotor ranges are ``[0, top_i]``. ``tubes`` (polynomials in
    ``z``, :func:`tube_polynomials`) and their motor pairs join the domain.

    Parameters
    ----------
    coords : MomentumCoordinates
        The coordinates ``z`` (radius ``R`` and speed-range tops).
    g : Polynomial
        The funnel polynomial in ``z`` (:func:`funnel_polynomial`).
    gain : float
        Its gain ``K`` (dimensionless), quoted in the domain's notes.
    box_margin : float, default 0.05
        Relative margin of the rates box around the funnel's projection.
    tubes : sequence of Polynomial, default ()
        Tube polynomials in ``z``.
    tube_pairs : sequence of tuple of int, default ()
        The 1-based failed motors of each tube, quoted in the notes.

    Returns
    -------
    Domain
        The funnel and the tubes as polynomials in ``y``, the bounding box (``p, q, r`` in rad/s, FRD body
        axes; rotor speeds in rad/s) and the notes.
    """
    sysm = coords.system
    inv_i = np.linalg.inv(np.asarray(sysm.vehicle.inertia, dtype=float))
    spin = np.asarray(sysm.vehicle.rotors.spin, dtype=float)
    h_parts = spin * coords.inertia_rotor * coords.tops
    h_max = max(float(np.sum(np.clip(h_parts, 0, None))), float(-np.sum(np.clip(h_parts, None, 0))))
    ext = (1 + box_margin) * (coords.radius * np.linalg.norm(inv_i, axis=1) + np.abs(inv_i[:, 2]) * h_max)
    box = np.zeros((sysm.n, 2))
    box[:3, 0], box[:3, 1] = -ext, ext
    box[3:, 1] = coords.tops
    failed = ", ".join(f"w{m}" for m in sysm.failed)
    notes = (
        f"momentum funnel |L|^2 / R^2 + {gain:.6g} sum_i w_i / top_i <= 1 (L = I Omega + sum_i s_i J_i w_i e_z the "
        f"total angular momentum, R = {coords.radius:.6g} N m s: the ball |L| <= R is invariant once the failed "
        f"rotors ({failed}) have stopped, and their decay keeps the funnel invariant while they spin); working rotor "
        f"speed in [0, {coords.tops[sysm.working - 1]:.6g}] rad/s; failed rotors (duty 0) below their start speeds"
    )
    if tube_pairs:
        notes += (
            "; tubes |w_i / top_i - w_k / top_k| <= width for the failed rotors "
            + ", ".join(f"({i}, {k})" for i, k in tube_pairs)
            + " (equal start speeds and identical spin-down: the speeds stay equal)"
        )
    return Domain([coords.poly_to_y(g), *(coords.poly_to_y(t) for t in tubes)], box, notes)
