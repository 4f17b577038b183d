"""Sum-of-squares programs for barrier functions: monomial bases, coefficient matrices and the convex steps.

A polynomial over a :class:`Basis` is a coefficient vector; the linear maps between coefficient vectors that the
barrier conditions need are sparse matrices:

* :func:`multiplication_matrix` ``M_p``: ``coeffs(p q) = M_p coeffs(q)``;
* :func:`lie_matrix` ``L_f``: ``coeffs(grad q . f) = L_f coeffs(q)``;
* :func:`gram_matrix` ``A``: ``coeffs(m^T Q m) = A vec(Q)`` for the monomial vector ``m`` of a half basis
  (column-major ``vec``), so that ``p = A vec(Q)`` with ``Q >= 0`` says that ``p`` is a sum of squares.

:class:`BarrierProgram` holds the conditions of docs/certificate.md for a system ``z_dot = F(z) + u G(z)`` with
two end inputs, in the form of the sum-of-squares relaxation (``Sigma``: sums of squares)::

    decrease_u:  -grad B . (F + u G) + sigma_u B - sum_j lambda_uj g_j - eps n(z)  in Sigma,  lambda_uj in Sigma
    target:      B - eps_t - sum_k mu_k t_k                                     in Sigma,  mu_k in Sigma
    normalised:  B(z0) = -1

(``g_j >= 0`` the domain, ``t_k >= 0`` the target region, ``n = 1`` or, for the margin polish, ``n = m^T m``:
the Gram matrix ``>= eps I``). Its steps, solved with cvxpy and the Clarabel interior-point solver, are convex
pieces of the bilinear problem in ``(B, sigma)``: the sigma-step (``B`` fixed), the B-step (``sigma`` fixed) and a
linearised joint step in a trust region (``sigma B ~ sigma_0 B + sigma B_0 - sigma_0 B_0``). Every step maximises
``eps``; nothing here depends on wall time.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import scipy.sparse as sp

from .polynomial import Polynomial, monomials

__all__ = [
    "Basis",
    "multiplication_matrix",
    "lie_matrix",
    "gram_matrix",
    "StepResult",
    "BarrierProgram",
]


class Basis:
    """All monomials in ``n_vars`` variables of degree ``min_degree .. degree``, graded (see :func:`monomials`).

    Parameters
    ----------
    n_vars : int
        Number of variables.
    degree : int
        Highest total degree.
    min_degree : int, default 0
        Lowest total degree.
    """

    def __init__(self, n_vars: int, degree: int, min_degree: int = 0):
        self.n_vars, self.degree = int(n_vars), int(degree)
        self.monomials = tuple(monomials(self.n_vars, self.degree, min_degree))
        self.index = {m: i for i, m in enumerate(self.monomials)}
        self.exponents = np.array(self.monomials, dtype=np.int64).reshape(len(self.monomials), self.n_vars)

    def __len__(self) -> int:
        """Return the number of monomials."""
        return len(self.monomials)

    def evaluate(self, points) -> np.ndarray:
        """Monomial values at ``points`` ``(N, n_vars)``: an ``(N, len(self))`` matrix."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        out = np.ones((pts.shape[0], len(self)))
        for i in range(self.n_vars):
            powers = pts[:, i : i + 1] ** np.arange(self.degree + 1)[None, :]
            out *= powers[:, self.exponents[:, i]]
        return out

    def coefficients(self, poly: Polynomial) -> np.ndarray:
        """Coefficient vector of ``poly`` (ValueError if it has a monomial outside the basis)."""
        out = np.zeros(len(self))
        for e, c in poly.terms.items():
            if e not in self.index:
                raise ValueError(f"monomial {e} is not in the basis of degree {self.degree}")
            out[self.index[e]] += c
        return out

    def polynomial(self, coefficients) -> Polynomial:
        """Return the polynomial of a coefficient vector."""
        c = np.asarray(coefficients, dtype=float)
        return Polynomial(self.n_vars, {m: float(v) for m, v in zip(self.monomials, c, strict=True) if v != 0.0})


def _shift(a, b):
    return tuple(x + y for x, y in zip(a, b, strict=True))


def multiplication_matrix(p: Polynomial, basis_in: Basis, basis_out: Basis) -> sp.csr_matrix:
    """Sparse ``M`` with ``coeffs(p q) = M coeffs(q)`` for ``q`` over ``basis_in``, result over ``basis_out``.

    Parameters
    ----------
    p : Polynomial
        The fixed factor.
    basis_in : Basis
        Basis of ``q``.
    basis_out : Basis
        Basis of ``p q`` (it must hold every product monomial: ``KeyError`` otherwise).

    Returns
    -------
    scipy.sparse.csr_matrix
        Shape ``(len(basis_out), len(basis_in))``.
    """
    rows, cols, vals = [], [], []
    for j, m in enumerate(basis_in.monomials):
        for e, c in p.terms.items():
            rows.append(basis_out.index[_shift(m, e)])
            cols.append(j)
            vals.append(c)
    return sp.csr_matrix((vals, (rows, cols)), shape=(len(basis_out), len(basis_in)))


def lie_matrix(field, basis_in: Basis, basis_out: Basis) -> sp.csr_matrix:
    """Sparse ``L`` with ``coeffs(grad q . field) = L coeffs(q)`` (``field``: one Polynomial per variable).

    Parameters
    ----------
    field : sequence of Polynomial
        The vector field, one polynomial per variable (in the units of the variables per second).
    basis_in : Basis
        Basis of ``q``.
    basis_out : Basis
        Basis of ``grad q . field`` (it must hold every monomial of the result: ``KeyError`` otherwise).

    Returns
    -------
    scipy.sparse.csr_matrix
        Shape ``(len(basis_out), len(basis_in))``.
    """
    rows, cols, vals = [], [], []
    for j, m in enumerate(basis_in.monomials):
        for i, fi in enumerate(field):
            if m[i] == 0:
                continue
            dm = list(m)
            dm[i] -= 1
            for e, c in fi.terms.items():
                rows.append(basis_out.index[_shift(tuple(dm), e)])
                cols.append(j)
                vals.append(c * m[i])
    return sp.csr_matrix((vals, (rows, cols)), shape=(len(basis_out), len(basis_in)))


def gram_matrix(half: Basis, basis_out: Basis) -> sp.csr_matrix:
    """Sparse ``A`` with ``coeffs(m^T Q m) = A vec(Q)`` (``m``: the monomials of ``half``, ``vec`` column-major).

    Parameters
    ----------
    half : Basis
        The monomial vector ``m``.
    basis_out : Basis
        Basis of ``m^T Q m`` (it must hold every product of two monomials of ``half``).

    Returns
    -------
    scipy.sparse.csr_matrix
        Shape ``(len(basis_out), len(half)**2)``.
    """
    n = len(half)
    rows, cols = [], []
    for a, ma in enumerate(half.monomials):
        for b, mb in enumerate(half.monomials):
            rows.append(basis_out.index[_shift(ma, mb)])
            cols.append(a + n * b)
    return sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(basis_out), n * n))


@dataclasses.dataclass(frozen=True)
class StepResult:
    """Outcome of one convex step.

    Attributes
    ----------
    status : str
        The solver status (``"optimal"``, ``"optimal_inaccurate"``, ``"infeasible"``, ``"solver_error"``, ...).
    eps : float
        The optimal decrease margin (``-inf`` when the step failed).
    barrier : ndarray or None
        Coefficients of ``B`` over :attr:`BarrierProgram.barrier_basis`.
    multipliers : tuple of ndarray or None
        ``(sigma_min, sigma_max)`` over :attr:`BarrierProgram.multiplier_basis`.
    seconds : float
        Wall time of the solve (reported only; never used to decide anything).
    """

    status: str
    eps: float
    barrier: np.ndarray | None
    multipliers: tuple | None
    seconds: float

    @property
    def ok(self) -> bool:
        """True if the solver returned a solution (optimal, possibly inaccurate)."""
        return self.status.startswith("optimal") and np.isfinite(self.eps)


class BarrierProgram:
    """The sum-of-squares conditions of a barrier ``B`` with multipliers ``sigma_u`` (module docstring).

    Parameters
    ----------
    fields : tuple of two lists of Polynomial
        ``F + u G`` at the two end inputs (1/s), one polynomial per variable.
    domain : list of Polynomial
        ``g_j >= 0`` on the domain (S-procedure multipliers ``lambda_uj``).
    target : list of Polynomial
        ``t_k >= 0`` on the target region (multipliers ``mu_k``).
    z0 : array
        The normalisation point (``B(z0) = -1``): the start.
    degree : int
        Degree of ``B`` (even).
    multiplier_degree : int, default 2
        Degree of ``sigma_u``.
    target_margin : float, default 0.02
        ``eps_t``: the target margin, fixed (in the units of ``B``, which is -1 at the start).
    solver_options : dict, optional
        Passed to Clarabel (default ``max_iter=400``).
    """

    def __init__(
        self,
        fields,
        domain,
        target,
        z0,
        degree: int,
        multiplier_degree: int = 2,
        target_margin: float = 0.02,
        solver_options=None,
    ):
        self.n = len(fields[0])
        self.degree, self.multiplier_degree = int(degree), int(multiplier_degree)
        self.target_margin = float(target_margin)
        self.solver_options = {"max_iter": 400} | dict(solver_options or {})
        field_degree = max(p.degree for f in fields for p in f)
        deg = max(self.degree - 1 + field_degree, self.degree + self.multiplier_degree)
        deg += deg % 2
        g_deg = max((g.degree for g in domain), default=2)
        t_deg = max((t.degree for t in target), default=2)
        self.barrier_basis = Basis(self.n, self.degree)
        self.multiplier_basis = Basis(self.n, self.multiplier_degree)
        self.decrease_basis = Basis(self.n, deg)
        self.decrease_half = Basis(self.n, deg // 2)
        lam_deg = deg - g_deg - (deg - g_deg) % 2
        self.lambda_half = Basis(self.n, lam_deg // 2)
        self.target_basis = Basis(self.n, self.degree)
        self.target_half = Basis(self.n, self.degree // 2)
        mu_deg = self.degree - t_deg - (self.degree - t_deg) % 2
        self.mu_half = Basis(self.n, mu_deg // 2)
        self.z0 = np.asarray(z0, dtype=float)
        self._lie = [lie_matrix(f, self.barrier_basis, self.decrease_basis) for f in fields]
        self._gram = gram_matrix(self.decrease_half, self.decrease_basis)
        lam_basis = Basis(self.n, 2 * (lam_deg // 2))
        lam_gram = gram_matrix(self.lambda_half, lam_basis)
        self._lam = [multiplication_matrix(g, lam_basis, self.decrease_basis) @ lam_gram for g in domain]
        self._tgram = gram_matrix(self.target_half, self.target_basis)
        mu_basis = Basis(self.n, 2 * (mu_deg // 2))
        mu_gram = gram_matrix(self.mu_half, mu_basis)
        self._mu = [multiplication_matrix(t, mu_basis, self.target_basis) @ mu_gram for t in target]
        self._at_z0 = self.barrier_basis.evaluate(self.z0[None])[0]
        one = Polynomial.constant(self.n, 1.0)
        self._one = self.decrease_basis.coefficients(one)
        self._t_one = self.target_basis.coefficients(one)
        self._norm = self._gram @ np.eye(len(self.decrease_half)).ravel(order="F")

    # ------------------------------------------------------------------ sizes
    def sizes(self) -> dict:
        """Gram-matrix sizes and coefficient counts."""
        return {
            "barrier_coefficients": len(self.barrier_basis),
            "multiplier_coefficients": len(self.multiplier_basis),
            "decrease_gram": len(self.decrease_half),
            "domain_multiplier_gram": len(self.lambda_half),
            "target_gram": len(self.target_half),
            "target_multiplier_gram": len(self.mu_half),
        }

    # ------------------------------------------------------------------ pieces
    def sigma_times(self, barrier) -> sp.csr_matrix:
        """``coeffs(sigma B) = M coeffs(sigma)`` for fixed barrier coefficients."""
        return multiplication_matrix(self.barrier_basis.polynomial(barrier), self.multiplier_basis, self.decrease_basis)

    def times_sigma(self, sigma) -> sp.csr_matrix:
        """``coeffs(sigma B) = M coeffs(B)`` for fixed multiplier coefficients."""
        return multiplication_matrix(self.multiplier_basis.polynomial(sigma), self.barrier_basis, self.decrease_basis)

    def _sos(self, cp, gram, size):
        q = cp.Variable((size, size), PSD=True)
        return gram @ cp.vec(q, order="F")

    def _conditions(self, cp, bvec, products, eps, relative: bool):
        """Constraints for both inputs (``products[k]``: the coefficient expression of ``sigma_k B``)."""
        cons = []
        norm = self._norm if relative else self._one
        for lie, prod in zip(self._lie, products, strict=True):
            expr = -(lie @ bvec) + prod - eps * norm
            for lam in self._lam:
                expr = expr - self._sos(cp, lam, len(self.lambda_half))
            cons.append(expr == self._sos(cp, self._gram, len(self.decrease_half)))
        return cons

    def _target(self, cp, bvec):
        expr = bvec - self.target_margin * self._t_one
        for mu in self._mu:
            expr = expr - self._sos(cp, mu, len(self.mu_half))
        return [expr == self._sos(cp, self._tgram, len(self.target_half))]

    def _solve(self, cp, problem, eps, unpack) -> StepResult:
        t0 = time.perf_counter()
        try:
            problem.solve(solver="CLARABEL", **self.solver_options)
        except cp.error.SolverError as exc:
            return StepResult(f"solver_error: {str(exc)[:60]}", -np.inf, None, None, time.perf_counter() - t0)
        seconds = time.perf_counter() - t0
        status = str(problem.status)
        if eps.value is None or not status.startswith("optimal"):
            return StepResult(status, -np.inf, None, None, seconds)
        barrier, sigma = unpack()
        return StepResult(status, float(eps.value), barrier, sigma, seconds)

    # ------------------------------------------------------------------ steps
    def sigma_step(self, barrier, relative: bool = False, bound: float = 1e4) -> StepResult:
        """Best multipliers for a fixed ``B``: the exact decrease margin ``eps`` of ``B`` (``relative``: Gram >= eps I).

        ``bound`` caps every multiplier coefficient (keeps the step bounded when ``B`` is poor).

        Parameters
        ----------
        barrier : array_like
            Coefficients of ``B`` over :attr:`barrier_basis`.
        relative : bool, default False
            Margin in the Gram form ``n = m^T m`` (the decrease Gram matrix ``>= eps I``) instead of ``n = 1``.
        bound : float, default 1e4
            Max-norm cap of each multiplier's coefficients.

        Returns
        -------
        StepResult
            ``eps``, ``barrier`` as given and the multipliers ``(sigma_min, sigma_max)``.
        """
        import cvxpy as cp

        barrier = np.asarray(barrier, dtype=float)
        eps = cp.Variable()
        sig = [cp.Variable(len(self.multiplier_basis)) for _ in self._lie]
        mat = self.sigma_times(barrier)
        cons = self._conditions(cp, barrier, [mat @ s for s in sig], eps, relative)
        cons += [cp.norm(s, "inf") <= bound for s in sig]
        prob = cp.Problem(cp.Maximize(eps), cons)
        return self._solve(cp, prob, eps, lambda: (barrier, tuple(np.array(s.value) for s in sig)))

    def barrier_step(self, sigma, bound: float = 1e4) -> StepResult:
        """Best ``B`` (normalised, target margin held) for fixed multipliers ``sigma``.

        Parameters
        ----------
        sigma : tuple of two array_like
            Coefficients of ``(sigma_min, sigma_max)`` over :attr:`multiplier_basis`.
        bound : float, default 1e4
            Max-norm cap of the coefficients of ``B``.

        Returns
        -------
        StepResult
            ``eps``, the new ``B`` and ``sigma`` as given.
        """
        import cvxpy as cp

        eps = cp.Variable()
        b = cp.Variable(len(self.barrier_basis))
        prods = [self.times_sigma(s) @ b for s in sigma]
        cons = self._conditions(cp, b, prods, eps, False) + self._target(cp, b)
        cons += [self._at_z0 @ b == -1.0, cp.norm(b, "inf") <= bound]
        prob = cp.Problem(cp.Maximize(eps), cons)
        return self._solve(cp, prob, eps, lambda: (np.array(b.value), tuple(np.asarray(s) for s in sigma)))

    def joint_step(self, barrier, sigma, radius_barrier: float, radius_sigma: float) -> StepResult:
        """Linearised joint step in ``(B, sigma)`` within trust regions (max-norm radii); ``eps`` is the linear one.

        Parameters
        ----------
        barrier : array_like
            Coefficients of ``B_0`` over :attr:`barrier_basis`: the linearisation point and trust-region centre.
        sigma : tuple of two array_like
            Coefficients of ``(sigma_min, sigma_max)_0`` over :attr:`multiplier_basis`.
        radius_barrier : float
            Trust-region radius of ``B``: ``max |B - B_0| <= radius_barrier`` over the coefficients.
        radius_sigma : float
            Trust-region radius of each multiplier's coefficients.

        Returns
        -------
        StepResult
            The margin of the linearised conditions, the new ``B`` and the new multipliers.
        """
        import cvxpy as cp

        b0 = np.asarray(barrier, dtype=float)
        eps = cp.Variable()
        b = cp.Variable(len(self.barrier_basis))
        sig = [cp.Variable(len(self.multiplier_basis)) for _ in self._lie]
        m_b0 = self.sigma_times(b0)
        prods = [self.times_sigma(s0) @ b + m_b0 @ (s - s0) for s, s0 in zip(sig, sigma, strict=True)]
        cons = self._conditions(cp, b, prods, eps, False) + self._target(cp, b)
        cons += [self._at_z0 @ b == -1.0, cp.norm(b - b0, "inf") <= radius_barrier]
        cons += [cp.norm(s - s0, "inf") <= radius_sigma for s, s0 in zip(sig, sigma, strict=True)]
        prob = cp.Problem(cp.Maximize(eps), cons)
        return self._solve(cp, prob, eps, lambda: (np.array(b.value), tuple(np.array(s.value) for s in sig)))

    def target_margin_of(self, barrier) -> StepResult:
        """Largest ``eps_t`` with ``B - eps_t - sum mu_k t_k`` in Sigma for a fixed ``B`` (a check of the target)."""
        import cvxpy as cp

        barrier = np.asarray(barrier, dtype=float)
        eps = cp.Variable()
        expr = barrier - eps * self._t_one
        for mu in self._mu:
            expr = expr - self._sos(cp, mu, len(self.mu_half))
        prob = cp.Problem(cp.Maximize(eps), [expr == self._sos(cp, self._tgram, len(self.target_half))])
        return self._solve(cp, prob, eps, lambda: (barrier, None))
