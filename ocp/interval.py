"""One control interval of the transcription: its map ``F``, the Jacobian of ``F`` and the Hessian of ``lambda^T F``.

An interval integrates the scaled dynamics with ``M`` classical RK4 sub-steps of ``h / M``, the input held
(:func:`relaxhover.jit.rk4_interval`)::

    y_0 = diag(x_scale) xs,   y_{j+1} = phi(y_j, u, h / M),   F(xs, u, h) = y_M / x_scale

:func:`interval_functions` returns the three functions the transcription maps over all intervals. They are
built one of two ways, with the same values (to round-off):

* ``flat`` (``M <=`` :data:`FLAT_MAX_SUBSTEPS`): one SX expression of the whole interval, differentiated
  by CasADi (``jacobian``, ``hessian``).
* ``substep`` (more sub-steps): the chain rule through the sub-steps. With ``S_j = d y_j / d(xs, u)``
  (``S_{j+1} = A_j S_j + [0, B_j]``, ``A_j, B_j`` the sub-step Jacobians) and the adjoints
  ``mu_M = lambda / x_scale``, ``mu_j = A_j^T mu_{j+1}``, the Hessian is exactly::

      d^2 (lambda^T F) / d(xs, u)^2 = sum_j T_j^T  [d^2 (mu_{j+1}^T phi) / d(y, u)^2](y_j, u)  T_j,
      T_j = [S_j; 0 I]

  an MX function that calls one SX function per sub-step quantity. The flat Hessian of many sub-steps is
  one long straight-line function; compiled, it runs slower per operation than the small sub-step function
  called ``M`` times, and takes far longer to compile (``benchmarks/bench_ocp.py`` prints both, docs/ocp.md).
  In the CasADi VM the flat functions are the faster ones: the transcription uses ``substep`` only when it
  is built with ``jit``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from relaxhover.jit import rk4_interval

__all__ = ["FLAT_MAX_SUBSTEPS", "interval_functions"]

#: Up to this many RK4 sub-steps the interval derivatives are one flat SX expression (module docstring).
FLAT_MAX_SUBSTEPS = 2


def _flat(xs, u, h, xn):
    """Jacobian and Hessian functions of the SX interval expression ``xn(xs, u, h)`` by CasADi's AD."""
    nx = xs.shape[0]
    lam = ca.SX.sym("lam", nx)
    z = ca.vertcat(xs, u)
    jac = ca.jacobian(xn, z)
    fjac = ca.Function(
        "jac_ocp_dyn",
        [xs, u, h, ca.SX.sym("out", ca.Sparsity(nx, 1))],
        [jac[:, :nx], jac[:, nx:], ca.jacobian(xn, h)],
    )
    fhes = ca.Function("ocp_hes", [xs, u, h, lam], [ca.triu(ca.hessian(ca.dot(lam, xn), z)[0])])
    return fjac, fhes


def _by_substep(ode, x_scale, substeps: int):
    nx, nu = ode.size1_in(0), ode.size1_in(1)
    y, u, dt, mu = ca.SX.sym("y", nx), ca.SX.sym("u", nu), ca.SX.sym("dt"), ca.SX.sym("mu", nx)
    phi = rk4_interval(ode, y, u, dt, 1)
    dstep = ca.Function(
        "rk4_step_jac", [y, u, dt], [phi, ca.jacobian(phi, y), ca.jacobian(phi, u), ca.jacobian(phi, dt)]
    )
    hstep = ca.Function("rk4_step_hes", [y, u, dt, mu], [ca.hessian(ca.dot(mu, phi), ca.vertcat(y, u))[0]])

    xs, um, h, lam = ca.MX.sym("xs", nx), ca.MX.sym("u", nu), ca.MX.sym("h"), ca.MX.sym("lam", nx)
    sc, isc = ca.DM(x_scale), ca.DM(1.0 / np.asarray(x_scale, float))
    d = h / substeps
    ys = [xs * sc]
    s = [ca.horzcat(ca.diag(sc), ca.MX(nx, nu))]  # S_j = d y_j / d(xs, u)
    s_h = ca.MX(nx, 1)  # d y_j / d h
    a_list = []
    for _ in range(substeps):
        yn, a, b, c = dstep(ys[-1], um, d)
        s_h = ca.mtimes(a, s_h) + c / substeps
        s.append(ca.mtimes(a, s[-1]) + ca.horzcat(ca.MX(nx, nx), b))
        ys.append(yn)
        a_list.append(a)
    jac = s[-1] * ca.repmat(isc, 1, nx + nu)
    fjac = ca.Function(
        "jac_ocp_dyn", [xs, um, h, ca.MX.sym("out", ca.Sparsity(nx, 1))], [jac[:, :nx], jac[:, nx:], s_h * isc]
    )
    e_u = ca.horzcat(ca.DM(nu, nx), ca.DM.eye(nu))
    mu_j = lam * isc
    hes = ca.MX(nx + nu, nx + nu)
    for j in range(substeps - 1, -1, -1):
        t_j = ca.vertcat(s[j], e_u)
        hes = hes + ca.mtimes([t_j.T, hstep(ys[j], um, d, mu_j), t_j])
        mu_j = ca.mtimes(a_list[j].T, mu_j)
    fhes = ca.Function("ocp_hes", [xs, um, h, lam], [ca.triu(hes)])
    return fjac, fhes


def interval_functions(ode: ca.Function, x_scale, substeps: int, method: str | None = None):
    """Return ``(F, jac_F, hes)``: one interval of the scaled dynamics and its exact derivatives.

    Parameters
    ----------
    ode : casadi.Function
        ``ode(x[nx], u[nu]) -> x_dot`` (SX-expandable), unscaled state.
    x_scale : (nx,) array
        Scaled state ``xs = x / x_scale``.
    substeps : int
        RK4 sub-steps per interval, M.
    method : {"flat", "substep"}, optional
        How the derivatives are built (module docstring); default ``flat`` for ``M <=``
        :data:`FLAT_MAX_SUBSTEPS`, else ``substep``.

    Returns
    -------
    F : casadi.Function
        ``ocp_dyn(xs[nx], u[nu], h) -> xs_next[nx]`` (SX).
    jac_F : casadi.Function
        ``jac_ocp_dyn(xs, u, h, out) -> (dF/dxs, dF/du, dF/dh)``, CasADi's signature of ``F.jacobian()``.
    hes : casadi.Function
        ``ocp_hes(xs, u, h, lam[nx]) -> triu(d^2 (lam^T F) / d(xs, u)^2)``, ``(nx + nu)`` square.
    """
    if method is None:
        method = "flat" if substeps <= FLAT_MAX_SUBSTEPS else "substep"
    if method not in ("flat", "substep"):
        raise ValueError(f"method must be 'flat' or 'substep', got {method!r}")
    nx, nu = ode.size1_in(0), ode.size1_in(1)
    xs, u, h = ca.SX.sym("xs", nx), ca.SX.sym("u", nu), ca.SX.sym("h")
    sc = ca.DM(x_scale)
    xn = rk4_interval(ode, xs * sc, u, h, substeps) / sc
    fdyn = ca.Function("ocp_dyn", [xs, u, h], [xn])
    fjac, fhes = _flat(xs, u, h, xn) if method == "flat" else _by_substep(ode, x_scale, substeps)
    return fdyn, fjac, fhes
