"""Weighted-least-squares control allocation, QCAT ``wls_alloc`` semantics (paper Eq. 20, docs/model.md).

Problem (QCAT form; W_v enters squared)::

    min_u  || W_u (u - u_d) ||^2 + gamma || W_v (B u - v) ||^2     s.t.  u_min <= u <= u_max
    <=>    min_u || A u - b ||^2,  A = [sqrt(gamma) W_v B; W_u],  b = [sqrt(gamma) W_v v; W_u u_d]

Active-set solver of Haerkegaard's QCAT ``wls_alloc``: start at the box centre with an empty working
set ``W = 0`` (all variables free); each iteration solves the equality-constrained least-squares
problem for the free variables; if the full step is feasible it is taken and the Lagrange multipliers
``lambda = W .* (A^T d)`` are checked (optimal if all ``lambda >= -tol``, otherwise the constraint with
the most negative multiplier leaves the working set); otherwise the largest feasible fraction of the
step is taken and the blocking variable is fixed at its bound (``W_i = sign(p_i)``). Ties go to the
lowest index (MATLAB ``min``).

Implementations with identical iterates:

* :func:`wls_alloc_numpy` -- plain NumPy, Python branching, ``numpy.linalg.lstsq`` on the free columns
  (the reference for the tests);
* :func:`wls_solve_sx` (and :func:`wls_alloc_sx`) -- CasADi SX for the compiled controller step. The
  least-squares sub-problem is solved exactly for the free variables by a Householder QR of a masked,
  fixed-size matrix: the column of a fixed variable i is replaced by the unit vector of its own W_u row
  (which has no other non-zero since W_u is diagonal) and that row's residual is set to 0, so the
  problem decouples exactly into the free-variable least squares and ``p_i = 0``. Every decision is a
  branch-free select (``if_else``). Two ways to run the iterations, with the same operations and results:
  *unrolled* (all ``n_iter`` iterations in the expression graph; a finished solve is carried through the
  rest, so the cost is that of the cap) and *early exit* (the first iteration unrolled, the others one
  call node to a never-inlined Function of nested conditionals that returns at convergence, so the cost
  follows the iterations actually used; the step stays an SX Function and generates plain C).

Both differ from the literal QCAT code in two places that are exact in exact arithmetic: the residual
``d = b - A u`` is recomputed after each step instead of updated incrementally, and a variable that
blocks a step is set exactly to its bound (QCAT lands there up to rounding).

Warm start (optional): QCAT's ``wls_alloc`` also accepts a start point and working set. Started from the
previous allocation's final working set (variables at its bounds, the others at the box centre), the
solver usually confirms it in one iteration. The minimiser of this strictly convex problem (W_u > 0) is
unique, so the converged result equals the cold start's up to rounding; a closed loop that amplifies
rounding (a tumbling vehicle) then follows a different trajectory, which is why the cold start stays the
default.

Iteration cap (``ControllerParams.wls_max_iter``, default 4 per rotor = 16 for a quadrotor; QCAT allows
100); the iteration counts of the reference scenarios behind this cap are in docs/model.md §M22. A step
that hits the cap returns the current feasible iterate with ``converged = 0`` (QCAT's behaviour after
i_max), which the simulator logs.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["wls_alloc_numpy", "wls_alloc_sx", "wls_solve_sx", "wls_function", "stack_problem", "warm_start_point"]

EPS = float(np.finfo(float).eps)
_TINY = float(np.finfo(float).tiny)


def stack_problem(B, v, Wv, Wu, ud, gamma):
    """Stacked least-squares data ``A = [sqrt(gamma) W_v B; W_u]``, ``b = [sqrt(gamma) W_v v; W_u u_d]``.

    Works for NumPy arrays (``Wv``, ``Wu`` given as 1-D diagonals).

    Parameters
    ----------
    B : (k, m) array_like
        Control effectiveness, pseudo-control units per input unit.
    v : (k,) array_like
        Pseudo-control demand.
    Wv : (k,) array_like
        Diagonal of W_v (weights of the pseudo-control errors).
    Wu : float or (m,) array_like
        Diagonal of W_u (weights of the input deviations), positive.
    ud : (m,) array_like
        Desired input, unit of the inputs.
    gamma : float
        Weight of the primary objective (pseudo-control error).

    Returns
    -------
    A : (k + m, m) ndarray
        Stacked matrix.
    b : (k + m,) ndarray
        Stacked right-hand side.
    """
    B = np.asarray(B, dtype=float)
    sg = np.sqrt(gamma)
    wv = np.asarray(Wv, dtype=float)
    wu = np.broadcast_to(np.asarray(Wu, dtype=float), (B.shape[1],))
    A = np.vstack([sg * wv[:, None] * B, np.diag(wu)])
    b = np.concatenate([sg * wv * np.asarray(v, dtype=float), wu * np.asarray(ud, dtype=float)])
    return A, b


def wls_alloc_numpy(B, v, umin, umax, Wv, Wu, ud, gamma, imax=100, tol=EPS, u=None, W=None):
    """QCAT ``wls_alloc`` in NumPy (reference implementation).

    Parameters
    ----------
    B : (k, m) array_like
        Control effectiveness, pseudo-control units per input unit.
    v : (k,) array_like
        Pseudo-control demand.
    umin, umax : (m,) array_like
        Input bounds (``umin <= umax``; equal bounds pin a variable), unit of the inputs.
    Wv : (k,) array_like
        Diagonal of W_v.
    Wu : float or (m,) array_like
        Diagonal of W_u (positive).
    ud : (m,) array_like
        Desired input, unit of the inputs.
    gamma : float
        Weight of the primary objective.
    imax : int
        Iteration limit (QCAT default 100).
    tol : float
        Optimality test ``lambda >= -tol`` (QCAT: eps).
    u, W : (m,) array_like, optional
        Start point and working set (default box centre, all free).

    Returns
    -------
    u : (m,) ndarray
        Solution (or last iterate).
    W : (m,) ndarray
        Working set (-1 lower bound, +1 upper bound, 0 free).
    iterations : int
        Iterations used (``imax`` if not converged).
    converged : bool
        True if the optimality test passed within ``imax`` iterations.
    """
    A, b = stack_problem(B, v, Wv, Wu, ud, gamma)
    umin = np.asarray(umin, dtype=float)
    umax = np.asarray(umax, dtype=float)
    m = A.shape[1]
    u = (umin + umax) / 2 if u is None else np.array(u, dtype=float)
    W = np.zeros(m) if W is None else np.array(W, dtype=float)
    d = b - A @ u
    for it in range(1, imax + 1):
        free = W == 0
        p = np.zeros(m)
        if np.any(free):
            p[free] = np.linalg.lstsq(A[:, free], d, rcond=None)[0]
        u_opt = u + p
        infeasible = ((u_opt < umin) | (u_opt > umax)) & free
        if not np.any(infeasible):
            u = u_opt
            d = b - A @ u
            lam = W * (A.T @ d)
            if np.all(lam >= -tol):
                return u, W, it, True
            W[int(np.argmin(lam))] = 0.0
        else:
            dist = np.ones(m)
            i_lo = free & (p < 0)
            i_hi = free & (p > 0)
            dist[i_lo] = (umin[i_lo] - u[i_lo]) / p[i_lo]
            dist[i_hi] = (umax[i_hi] - u[i_hi]) / p[i_hi]
            i_a = int(np.argmin(dist))
            u = u + dist[i_a] * p
            u[i_a] = umin[i_a] if p[i_a] < 0 else umax[i_a]
            d = b - A @ u
            W[i_a] = np.sign(p[i_a])
    return u, W, imax, False


def _householder_lstsq(rows, rhs):
    """Least-squares solution of a full-column-rank (r x m) system given as lists of SX scalars."""
    R = [list(row) for row in rows]
    y = list(rhs)
    nr, m = len(R), len(R[0])
    for j in range(m):
        col = [R[i][j] for i in range(j, nr)]
        normx = ca.sqrt(sum(c * c for c in col))
        x0 = col[0]
        alpha = ca.if_else(x0 >= 0, -normx, normx)
        v = [x0 - alpha] + col[1:]
        vtv = 2.0 * normx * (normx + ca.fabs(x0))
        # vtv > 0 for a full-column-rank matrix, and vtv + tiny == vtv unless vtv < 2^-969: the term only keeps
        # a zero column finite, without a select (CasADi distributes a product with a select over every update)
        beta = 2.0 / (vtv + _TINY)
        for c in range(j + 1, m):
            s = beta * sum(v[i - j] * R[i][c] for i in range(j, nr))
            for i in range(j, nr):
                R[i][c] = R[i][c] - s * v[i - j]
        s = beta * sum(v[i - j] * y[i] for i in range(j, nr))
        for i in range(j, nr):
            y[i] = y[i] - s * v[i - j]
        R[j][j] = alpha
    p = [None] * m
    for j in reversed(range(m)):
        acc = y[j] - sum((R[j][c] * p[c] for c in range(j + 1, m)), ca.SX(0))
        p[j] = acc / R[j][j]
    return p


def _sel(c, nc, a, b):
    """``if_else(c, a, b)`` with the negation ``nc = !c`` shared (the operations of ``casadi.if_else``)."""
    return ca.if_else(c, a, 0.0) + ca.if_else(nc, b, 0.0)


def _all(flags):
    out = flags[0]
    for f in flags[1:]:
        out = ca.logic_and(out, f)
    return out


def _any(flags):
    out = flags[0]
    for f in flags[1:]:
        out = ca.logic_or(out, f)
    return out


def _argmin_onehot(vals):
    """Minimum and one-hot indicator (1.0/0.0) of its first occurrence (branch-free, ties to the lowest index)."""
    best, idx = vals[0], ca.SX(0.0)
    for i in range(1, len(vals)):
        c = vals[i] < best
        nc = ca.logic_not(c)
        best = _sel(c, nc, vals[i], best)
        idx = _sel(c, nc, float(i), idx)
    return best, [idx == j for j in range(len(vals))]


def _active_set_iteration(A, b, k, lo, hi, u, W, done, iters, tol):
    """One branch-free QCAT iteration on the stacked problem; a finished solve (``done = 1``) is kept."""
    m = len(lo)
    nr = len(b)

    def residual(uu):
        return [b[r] - sum(A[r][j] * uu[j] for j in range(m) if not _is_zero(A[r][j])) for r in range(nr)]

    free = [W[i] == 0 for i in range(m)]
    d = residual(u)
    rows = [[A[r][j] * free[j] for j in range(m)] for r in range(k)]
    rows += [[(A[k + i][i] * free[i] + (1 - free[i])) if i == j else ca.SX(0.0) for j in range(m)] for i in range(m)]
    rhs = d[:k] + [d[k + i] * free[i] for i in range(m)]
    p = [pi * fi for pi, fi in zip(_householder_lstsq(rows, rhs), free, strict=True)]
    u_opt = [u[i] + p[i] for i in range(m)]
    infeasible = _any([ca.logic_and(free[i], ca.logic_or(u_opt[i] < lo[i], u_opt[i] > hi[i])) for i in range(m)])
    feasible = ca.logic_not(infeasible)
    # feasible branch: accept the step, test the multipliers, free the most negative one
    d1 = residual(u_opt)
    lam = [W[j] * sum(A[r][j] * d1[r] for r in range(nr) if not _is_zero(A[r][j])) for j in range(m)]
    optimal = _all([lam[j] >= -tol for j in range(m)])
    _, neg = _argmin_onehot(lam)
    not_opt = ca.logic_not(optimal)
    W_feas = [W[j] * (1 - ca.logic_and(neg[j], not_opt)) for j in range(m)]
    # infeasible branch: step to the first bound, fix the blocking variable there
    neg_p = [p[i] < 0 for i in range(m)]
    pos_p = [ca.logic_not(c) for c in neg_p]
    dist = []
    for i in range(m):
        moving = ca.logic_and(free[i], ca.logic_or(neg_p[i], p[i] > 0))
        still = ca.logic_not(moving)
        to_bound = _sel(neg_p[i], pos_p[i], lo[i] - u[i], hi[i] - u[i])
        # p_i + 0 = p_i where the variable moves; 1 where it does not (p_i = 0 there): the discarded quotient
        # stays finite, so that derivatives (0 * d(quotient) in the select) stay finite too
        dist.append(_sel(moving, still, to_bound / (p[i] + still), 1.0))
    alpha, blk = _argmin_onehot(dist)
    u_inf, W_inf = [], []
    for i in range(m):
        nblk = ca.logic_not(blk[i])
        u_inf.append(_sel(blk[i], nblk, _sel(neg_p[i], pos_p[i], lo[i], hi[i]), u[i] + alpha * p[i]))
        W_inf.append(_sel(blk[i], nblk, _sel(neg_p[i], pos_p[i], -1.0, 1.0), W[i]))
    active = ca.logic_not(done)
    step_inf = ca.logic_and(active, infeasible)
    step_feas = ca.logic_and(active, feasible)

    def pick(x_inf, x_feas, x_old):
        return ca.if_else(step_inf, x_inf, 0.0) + ca.if_else(step_feas, x_feas, 0.0) + ca.if_else(done, x_old, 0.0)

    u = [pick(u_inf[i], u_opt[i], u[i]) for i in range(m)]
    W = [pick(W_inf[i], W_feas[i], W[i]) for i in range(m)]
    done = ca.logic_or(done, ca.logic_and(feasible, optimal))
    return u, W, done, iters + active


def wls_solve_sx(B, v, umin, umax, Wv, Wu, ud, gamma, n_iter, tol=EPS, W0=None, early_exit=False):
    """QCAT ``wls_alloc`` in CasADi SX with at most ``n_iter`` active-set iterations.

    Parameters
    ----------
    B : SX or DM (k, m)
        Control effectiveness, pseudo-control units per input unit.
    v : SX or DM (k,)
        Pseudo-control demand.
    umin, umax : SX or DM (m,)
        Input bounds, unit of the inputs.
    Wv : SX or DM (k,)
        Diagonal of W_v.
    Wu : float, (m,) array_like or SX (m,)
        Positive diagonal of W_u.
    ud : SX or DM (m,)
        Desired input, unit of the inputs.
    gamma : SX or float
        Weight of the primary objective.
    n_iter : int
        Number of iterations (the cap).
    tol : float
        Optimality test ``lambda >= -tol``.
    W0 : SX (m,), optional
        Start working set (warm start, e.g. the final set of the previous allocation): variables with
        ``W0 < 0`` start at their lower bound, ``W0 > 0`` at their upper bound, the others free at the box
        centre. Default: cold start (all free at the box centre, QCAT's default).
    early_exit : bool
        False: all ``n_iter`` iterations are unrolled branch-free (``if_else``) into the expression graph;
        a finished solve is carried through the remaining ones. True: the first iteration is unrolled, the
        others are one call node (a never-inlined Function of nested ``casadi.Function.if_else``
        conditionals) that stops at convergence, so evaluation and generated C run only the iterations
        that are used. Both evaluate the same operations in the same order: identical results.

    Returns
    -------
    u : SX (m,)
        Solution or the iterate after ``n_iter`` iterations.
    W : SX (m,)
        Final working set (-1 lower bound, +1 upper bound, 0 free).
    iterations : SX
        Iterations used (``n_iter`` when not converged).
    converged : SX
        1.0 if the optimality test passed within the cap, else 0.0.
    """
    A, b, lo, hi = _stack_sx(B, v, umin, umax, Wv, Wu, ud, gamma)
    k = len(b) - len(lo)
    u, W = _start_sx(lo, hi, W0)
    done = ca.SX(0.0)
    iters = ca.SX(0.0)
    n_unrolled = min(n_iter, 1) if early_exit else n_iter
    for _ in range(n_unrolled):
        u, W, done, iters = _active_set_iteration(A, b, k, lo, hi, u, W, done, iters, tol)
    if n_iter > n_unrolled:
        rest, data = _remaining_iterations(A, b, k, lo, hi, n_iter - n_unrolled, tol)
        u, W, done, iters = rest(data, ca.vertcat(*u), ca.vertcat(*W), done, iters)
        return u, W, iters, done
    return ca.vertcat(*u), ca.vertcat(*W), iters, done


def _remaining_iterations(A, b, k, lo, hi, n_rest, tol):
    """Never-inlined Function of up to ``n_rest`` iterations that stops at convergence, and its data vector.

    ``rest(data, u, W, done, iterations) -> (u, W, done, iterations)``; ``data`` holds the non-constant
    entries of ``A``, ``b`` and the bounds (constants, e.g. the ``W_u`` block, are built into the iteration).
    Nested conditionals: level j runs one iteration and, unless it converged, level j - 1.
    """
    m = len(lo)
    flat = [A[r][j] for r in range(k + m) for j in range(m)] + list(b) + list(lo) + list(hi)
    sym_flat, data_sym, data_expr = [], [], []
    for e in flat:
        if isinstance(e, ca.SX) and e.is_constant():
            sym_flat.append(e)
        else:
            s = ca.SX.sym(f"d{len(data_sym)}")
            sym_flat.append(s)
            data_sym.append(s)
            data_expr.append(e)
    nA = (k + m) * m
    A_s = [sym_flat[r * m : (r + 1) * m] for r in range(k + m)]
    b_s = sym_flat[nA : nA + k + m]
    lo_s = sym_flat[nA + k + m : nA + k + 2 * m]
    hi_s = sym_flat[nA + k + 2 * m :]
    data = ca.vertcat(*data_sym)
    u_s, W_s, done_s, it_s = ca.SX.sym("u", m), ca.SX.sym("W", m), ca.SX.sym("done"), ca.SX.sym("iterations")
    u1, W1, done1, it1 = _active_set_iteration(
        A_s, b_s, k, lo_s, hi_s, [u_s[i] for i in range(m)], [W_s[i] for i in range(m)], done_s, it_s, tol
    )
    names = ["data", "u", "W", "done", "iterations"]
    out_names = [f"{nm}_next" for nm in names[1:]]
    state = [data, u_s, W_s, done_s, it_s]
    f_iter = ca.Function("wls_iteration", state, [ca.vertcat(*u1), ca.vertcat(*W1), done1, it1], names, out_names)
    f_keep = ca.Function("wls_keep", state, state[1:], names, out_names)
    mx = [ca.MX.sym(nm, x.sparsity()) for nm, x in zip(names, state, strict=True)]
    level = f_iter  # one iteration left
    for j in range(2, n_rest + 1):
        guarded = ca.Function.if_else(f"wls_next_{j - 1}", f_keep, level)  # (done, data, state) -> state
        out = f_iter(*mx)
        level = ca.Function(f"wls_iterations_{j}", mx, guarded(out[2], mx[0], *out), names, out_names)
    top = ca.Function.if_else(f"wls_next_{n_rest}", f_keep, level)
    rest = ca.Function(f"wls_rest_{n_rest}", mx, top(mx[3], *mx), names, out_names, {"never_inline": True})
    return rest, ca.vertcat(*data_expr)


def _stack_sx(B, v, umin, umax, Wv, Wu, ud, gamma):
    """Rows of ``A`` (lists of SX scalars, structural zeros in the ``W_u`` block), ``b`` and the bounds."""
    B = ca.SX(B)
    k, m = B.shape
    sg = ca.sqrt(gamma)
    wv = ca.SX(Wv)
    wu = np.broadcast_to(np.asarray(Wu, dtype=float), (m,)) if not isinstance(Wu, ca.SX) else Wu
    A_top = [[sg * wv[i] * B[i, j] for j in range(m)] for i in range(k)]
    A_bot = [[(ca.SX(wu[i]) if i == j else ca.SX(0.0)) for j in range(m)] for i in range(m)]
    b = [sg * wv[i] * v[i] for i in range(k)] + [wu[i] * ud[i] for i in range(m)]
    return A_top + A_bot, b, [umin[i] for i in range(m)], [umax[i] for i in range(m)]


def _start_sx(lo, hi, W0):
    """Start point and working set: box centre, all free (cold) or at the bounds of ``sign(W0)`` (warm)."""
    m = len(lo)
    u = [(lo[i] + hi[i]) / 2 for i in range(m)]
    if W0 is None:
        return u, [ca.SX(0.0)] * m
    W, u_ws = [], []
    for i in range(m):
        at_lo, at_hi = W0[i] < 0, W0[i] > 0
        W.append(ca.if_else(at_lo, -1.0, 0.0) + ca.if_else(at_hi, 1.0, 0.0))
        u_ws.append(
            ca.if_else(at_lo, lo[i], 0.0)
            + ca.if_else(at_hi, hi[i], 0.0)
            + ca.if_else(ca.logic_not(ca.logic_or(at_lo, at_hi)), u[i], 0.0)
        )
    return u_ws, W


def wls_alloc_sx(B, v, umin, umax, Wv, Wu, ud, gamma, n_iter, tol=EPS, W0=None, early_exit=False):
    """:func:`wls_solve_sx` without the working set: ``(u, iterations, converged)``.

    Parameters
    ----------
    B : SX or DM (k, m)
        Control effectiveness, pseudo-control units per input unit.
    v : SX or DM (k,)
        Pseudo-control demand.
    umin, umax : SX or DM (m,)
        Input bounds, unit of the inputs.
    Wv : SX or DM (k,)
        Diagonal of W_v.
    Wu : float, (m,) array_like or SX (m,)
        Positive diagonal of W_u.
    ud : SX or DM (m,)
        Desired input, unit of the inputs.
    gamma : SX or float
        Weight of the primary objective.
    n_iter : int
        Number of iterations (the cap).
    tol : float
        Optimality test ``lambda >= -tol``.
    W0 : SX (m,), optional
        Start working set (warm start, see :func:`wls_solve_sx`); default cold start.
    early_exit : bool
        Stop at convergence instead of unrolling all ``n_iter`` iterations (see :func:`wls_solve_sx`).

    Returns
    -------
    u : SX (m,)
        Solution or the iterate after ``n_iter`` iterations.
    iterations : SX
        Iterations used.
    converged : SX
        1.0 if the optimality test passed within the cap, else 0.0.
    """
    u, _, it, conv = wls_solve_sx(B, v, umin, umax, Wv, Wu, ud, gamma, n_iter, tol, W0, early_exit)
    return u, it, conv


def _is_zero(e) -> bool:
    """Return True for a structural/constant zero SX scalar (skipped in sums)."""
    return isinstance(e, ca.SX) and e.is_zero()


def wls_function(
    k: int, m: int, n_iter: int, tol=EPS, name="wls_alloc", opts=None, early_exit=False, warm_start=False
) -> ca.Function:
    """Build a stand-alone CasADi Function of :func:`wls_solve_sx` (for tests and benchmarks).

    ``opts`` is passed to ``casadi.Function`` (e.g. the jit options). Inputs ``(B[k x m], v[k],
    umin[m], umax[m], Wv[k], Wu[m], ud[m], gamma)`` and, with ``warm_start``, the start working set
    ``W0[m]``; outputs ``(u[m], iterations, converged)`` and, with ``warm_start``, the final working set
    ``W[m]``. ``early_exit``: see :func:`wls_solve_sx`.

    Parameters
    ----------
    k : int
        Number of pseudo-controls (rows of B).
    m : int
        Number of inputs (columns of B).
    n_iter : int
        Iteration cap.
    tol : float
        Optimality test ``lambda >= -tol``.
    name : str
        Name of the Function.
    opts : dict, optional
        Options of ``casadi.Function``.
    early_exit : bool
        Stop at convergence (see :func:`wls_solve_sx`).
    warm_start : bool
        Add the start working set ``W0`` as an input and the final working set ``W`` as an output.

    Returns
    -------
    casadi.Function
        ``name(B, v, umin, umax, Wv, Wu, ud, gamma[, W0]) -> (u, iterations, converged[, W])``.
    """
    B = ca.SX.sym("B", k, m)
    syms = [B] + [ca.SX.sym(nm, n) for nm, n in (("v", k), ("umin", m), ("umax", m), ("Wv", k), ("Wu", m), ("ud", m))]
    syms.append(ca.SX.sym("gamma"))
    names_in = ["B", "v", "umin", "umax", "Wv", "Wu", "ud", "gamma"]
    W0 = ca.SX.sym("W0", m) if warm_start else None
    u, W, it, conv = wls_solve_sx(*syms, n_iter, tol, W0, early_exit)
    outs, names_out = [u, it, conv], ["u", "iterations", "converged"]
    if warm_start:
        syms, names_in = [*syms, W0], [*names_in, "W0"]
        outs, names_out = [*outs, W], [*names_out, "W"]
    return ca.Function(name, syms, outs, names_in, names_out, {} if opts is None else opts)


def warm_start_point(umin, umax, W):
    """NumPy start point of a warm start from working set ``W`` (as :func:`wls_solve_sx` with ``W0``).

    Returns ``(u0, W)``: ``u0`` at the lower/upper bound where ``W < 0`` / ``W > 0``, else the box centre;
    ``W`` reduced to -1/0/+1.

    Parameters
    ----------
    umin, umax : (m,) array_like
        Input bounds, unit of the inputs.
    W : (m,) array_like
        Working set (only the sign of each entry is used).

    Returns
    -------
    u0 : (m,) ndarray
        Start point, unit of the inputs.
    W : (m,) ndarray
        ``sign(W)``: -1 lower bound, +1 upper bound, 0 free.
    """
    umin, umax = np.asarray(umin, dtype=float), np.asarray(umax, dtype=float)
    W = np.sign(np.asarray(W, dtype=float))
    u0 = np.where(W < 0, umin, np.where(W > 0, umax, (umin + umax) / 2))
    return u0, W
