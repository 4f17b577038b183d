"""The failure OCP as a :class:`~ocp.transcription.Transcription`, with stage settings for continuation.

One NLP is built per problem and re-solved with different *bounds and parameters* only (no
rebuild between continuation stages):

* ``P[1]``: weight of the objective (1 in the real problem, small in a feasibility stage);
* ``P[0] = W`` (m): weight of the soft terminal penalty ``W * sum((r_i / c_i)^2)`` (``c`` the
  natural scales of :mod:`ocp.problem`); ``W = 0`` in the final, hard-constrained stage.
* terminal constraints ``|r_i / tol_i| <= 1`` (hard) or unbounded (soft stage);
* per-interval upper bounds on the duty (:meth:`OcpNlp.failed_duty_bound`: zero for the failed rotors in
  the real problem; a caller may pass others).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .problem import TripleFailureProblem, state_scale
from .transcription import NlpSolution, Transcription

__all__ = ["OcpNlp"]


class OcpNlp:
    """NLP of a :class:`TripleFailureProblem` (see module docstring).

    Parameters
    ----------
    problem : TripleFailureProblem
        The OCP (plant, grid, objective, terminal conditions).
    jit : bool
        Compile the interval functions with gcc (cached by hash), VM fallback.
    cache_dir : str or Path, optional
        Folder of the compiled libraries (default :func:`relaxhover.jit.default_cache_dir`).
    """

    def __init__(self, problem: TripleFailureProblem, jit: bool = True, cache_dir=None):
        self.problem = pb = problem
        plant = pb.plant
        self.lay = lay = plant.layout
        self.nx, self.nu, self.N = plant.nx, plant.n_rotors, pb.intervals
        iz = lay.position_ned.start + 2
        working = list(pb.working)
        pen_scale = ca.DM(pb.penalty_scale())
        maxloss = pb.objective == "max-altitude-loss"
        pos = lay.position_ned

        def cost(X, U, E, P, h):
            T = h * len(U)
            if maxloss:
                j = E[0]
            elif pb.objective == "altitude-integral":
                j = sum(h * (X[k][iz] - X[0][iz]) ** 2 for k in range(1, len(X))) / T
            else:
                j = sum(h * ca.sumsqr(X[k][pos] - X[0][pos]) for k in range(1, len(X))) / T
            reg = sum(ca.sumsqr(U[k + 1][working] - U[k][working]) for k in range(len(U) - 1))
            if maxloss and pb.altitude_weight > 0:
                j = j + pb.altitude_weight * sum(h * (X[k][iz] - X[0][iz]) ** 2 for k in range(1, len(X))) / T
            r = pb.terminal_residual(X[-1], scaled=False) / pen_scale
            # proximal term P[2] * |w_states - P[3:]|^2 on the scaled states (continuation stages only)
            ws = ca.vertcat(*[X[k] / ca.DM(sc) for k in range(len(X))])
            prox = P[2] * ca.sumsqr(ws - P[3:])
            return P[1] * j + pb.regularization * reg + P[0] * ca.sumsqr(r) + prox

        def constraints(X, U, E, P, h):
            g = []
            if maxloss:
                g = [X[k][iz] - X[0][iz] - E[0] for k in range(1, len(X))]
            return ca.vertcat(*g, pb.terminal_residual(X[-1], scaled=True))

        xdot = plant.f
        sc = state_scale(self.nu)
        self.n_states_total = self.nx * (self.N + 1)
        self.tr = Transcription(
            xdot,
            pb.horizon,
            pb.intervals,
            pb.substeps,
            state_scale(self.nu),
            cost,
            constraints,
            n_extra=1,
            n_params=3 + self.nx * (self.N + 1),
            jit=jit,
            cache_dir=cache_dir,
        )
        self.n_alt = self.N if maxloss else 0
        self._roll = self.tr.interval_function.mapaccum("roll", self.N)

    # ------------------------------------------------------------------ helpers
    @property
    def t(self) -> np.ndarray:
        """Grid times ``(N+1,)``, s."""
        return np.linspace(0.0, self.problem.horizon, self.N + 1)

    def rollout(self, u: np.ndarray, x0=None) -> np.ndarray:
        """Open-loop states ``(nx, N+1)`` of the transcription's integrator under controls ``u (nu, N)``.

        Parameters
        ----------
        u : (nu, N) ndarray
            Duty cycles of all rotors, held per interval (dimensionless).
        x0 : (nx,) array_like, optional
            Initial plant state (default: the problem's).

        Returns
        -------
        (nx, N+1) ndarray
            Plant states on the grid (unscaled, :class:`relaxhover.plant.StateLayout` order, SI).
        """
        x0 = self.problem.x0 if x0 is None else np.asarray(x0, float)
        sc = state_scale(self.nu)[:, None]
        xs = np.array(self._roll(x0 / sc[:, 0], u, self.tr.h))
        return np.hstack([x0[:, None], xs * sc])

    def failed_duty_bound(self) -> np.ndarray:
        """Upper duty bounds ``(nu, N)``: ``duty_max`` for the working rotors, 0 for the failed ones."""
        ub = np.full((self.nu, self.N), self.problem.vehicle.motor.duty_max)
        for j in range(self.nu):
            if j not in self.problem.working:
                ub[j] = 0.0
        return ub

    def solve(
        self,
        guess_x,
        guess_u,
        *,
        loss=None,
        penalty=0.0,
        hard=True,
        u_ub=None,
        x0=None,
        lam=None,
        ipopt=None,
        progress=None,
        label="ocp",
        weight=1.0,
        prox=None,
    ) -> NlpSolution:
        """Solve one stage.

        Parameters
        ----------
        guess_x, guess_u : ndarray
            Initial guess (unscaled), ``(nx, N+1)`` and ``(nu, N)``.
        loss : float, optional
            Initial guess of the epigraph variable, m (default: from ``guess_x``).
        penalty : float
            Soft terminal weight W (m).
        hard : bool
            Enforce ``|r_i| <= tol_i`` as constraints.
        prox : (float, ndarray), optional
            Proximal weight and centre ``(rho, x_ref (nx, N+1))``: adds ``rho |x/x_scale - x_ref/x_scale|^2``
            (a proximal-point step that keeps a continuation stage near the previous optimum).
        weight : float
            Weight of the objective (1 in the real problem; small in a feasibility stage, where the
            control-rate regularisation then dominates).
        u_ub : (nu, N) ndarray, optional
            Duty upper bounds (default: failed rotors at 0 over the whole horizon).
        x0 : ndarray, optional
            Initial state (default: the problem's).
        lam : (lam_g, lam_x), optional
            Multipliers for a warm start.
        ipopt : dict, optional
            IPOPT options that override the defaults of :meth:`ocp.transcription.Transcription.solver`.
        progress : callable, optional
            Receives one-line progress messages (one per IPOPT iteration).
        label : str
            Stage label of the progress lines and error messages.

        Returns
        -------
        NlpSolution
            The IPOPT result on the grid (its ``success`` says whether IPOPT reported success).

        Raises
        ------
        WallTimeExceeded
            The transcription's wall-time safety net was reached.
        SolverError
            IPOPT aborted (an evaluation error).
        """
        pb, veh = self.problem, self.problem.vehicle
        x0 = pb.x0 if x0 is None else np.asarray(x0, float)
        x_lb = np.full((self.nx, self.N + 1), -np.inf)
        x_ub = np.full((self.nx, self.N + 1), np.inf)
        # no bound on rotor speeds: u >= 0 keeps w >= 0 through Eq. 7 already, and a bound w >= 0 on the
        # failed rotors (which decay to 0 and stay there) would be weakly active on most of the grid,
        # a degenerate constraint set on which IPOPT's steps collapse
        x_lb[self.lay.quaternion_bg, :] = -1.5
        x_ub[self.lay.quaternion_bg, :] = 1.5
        x_lb[:, 0] = x_ub[:, 0] = x0
        u_lb = np.full((self.nu, self.N), veh.motor.duty_min)
        u_ub = self.failed_duty_bound() if u_ub is None else u_ub
        for j in range(self.nu):
            if j not in pb.working:
                u_lb[j] = 0.0
        u_lb = np.minimum(u_lb, u_ub)
        # the epigraph variable is free: with a bound s >= 0, a zero-loss optimum (the vehicle need not sink)
        # makes the bound and many altitude constraints active at once, a degenerate point on which the
        # hard stage runs to its iteration cap; free, s is max_k (z_k - z_0), slightly negative there
        lbw, ubw = self.tr.bounds(x_lb, x_ub, u_lb, u_ub, [-np.inf], [np.inf])
        gx = np.array(guess_x, float).copy()
        gx[:, 0] = x0
        iz = self.lay.position_ned.start + 2
        s0 = max(0.0, float(np.max(gx[iz] - gx[iz, 0]))) if loss is None else loss
        w0 = np.clip(self.tr.pack(gx, np.clip(guess_u, u_lb, u_ub), [s0]), lbw, ubw)
        nt = pb.n_terminal
        tb = 1.0 if hard else np.inf
        lbg = np.concatenate([np.full(self.n_alt, -np.inf), np.full(nt, -tb)])
        ubg = np.concatenate([np.zeros(self.n_alt), np.full(nt, tb)])
        lg, lx = (None, None) if lam is None else lam
        if prox is None:
            pp = np.concatenate([[penalty, weight, 0.0], np.zeros(self.n_states_total)])
        else:
            xr = np.asarray(prox[1], float) / state_scale(self.nu)[:, None]
            pp = np.concatenate([[penalty, weight, float(prox[0])], xr.T.ravel()])
        return self.tr.solve(
            w0, lbw, ubw, lbg, ubg, p=pp, lam_g0=lg, lam_x0=lx, ipopt_options=ipopt, progress=progress, label=label
        )

    def max_altitude_loss(self, x) -> float:
        """Return the largest ``z(t) - z(0)`` of the states ``x (nx, N+1)``, m (NED z is down)."""
        iz = self.lay.position_ned.start + 2
        return float(np.max(x[iz] - x[iz, 0]))
