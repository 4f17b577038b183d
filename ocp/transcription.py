"""Multiple-shooting transcription with an exact, block-assembled Hessian (IPOPT + MUMPS).

The horizon ``[0, T]`` is split into ``N`` equal intervals of length ``h = T/N``. The control is
piecewise constant; each interval is integrated with ``M`` classical RK4 sub-steps of ``h/M``
(input held; :func:`relaxhover.jit.rk4_interval`). Decision variables are *scaled* and interleaved per interval::

    w = [xs_0, u_0, xs_1, u_1, ..., xs_{N-1}, u_{N-1}, xs_N, e]      x = diag(x_scale) xs

with ``e`` a few extra scalar variables (for instance the epigraph variable of a min-max
objective). The shooting defects are ``F(x_k, u_k)/x_scale - xs_{k+1} = 0``.

Derivatives are exact. The per-interval value, Jacobian and Hessian of ``lambda^T F`` are SX
functions of one interval (optionally compiled with gcc through
:func:`relaxhover.jit.compile_function`, cached by content hash, VM fallback), evaluated for
all intervals with ``Function.map`` and assembled into the block-diagonal sparse KKT blocks that
IPOPT receives through the ``jac_g`` / ``hess_lag`` options. Everything else (objective,
path/terminal constraints, which touch few variables) is one SX function of ``w`` differentiated by
CasADi. This makes an exact-Hessian evaluation far cheaper than that of a fully expanded NLP
(``benchmarks/bench_ocp.py`` times both).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from relaxhover.errors import InputError, SolverError
from relaxhover.jit import compile_function

from .interval import interval_functions

__all__ = ["Transcription", "NlpSolution", "WallTimeExceeded", "IPOPT_SUCCESS"]

IPOPT_SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


class WallTimeExceeded(SolverError):
    """The wall-time safety net of :meth:`Transcription.solve` stopped IPOPT (never a result)."""


@dataclass(frozen=True, eq=False)
class NlpSolution:
    """Raw result of one IPOPT call on a :class:`Transcription`.

    Attributes
    ----------
    x : (nx, N+1) ndarray
        States on the grid (unscaled).
    u : (nu, N) ndarray
        Piecewise-constant controls.
    extra : (n_extra,) ndarray
    w, lam_g, lam_x : ndarray
        Scaled primal vector and multipliers (for warm starts).
    objective : float
    status : str
        IPOPT return status.
    success : bool
    iterations : int
    wall_s : float
    """

    x: np.ndarray
    u: np.ndarray
    extra: np.ndarray
    w: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray
    objective: float
    status: str
    success: bool
    iterations: int
    wall_s: float


class _Monitor(ca.Callback):
    """IPOPT iteration callback: progress line and the wall-time safety net.

    Per iteration it sends ``sink`` one line (stage label, iteration, objective, max constraint
    violation ``inf_pr`` of the unscaled NLP constraints) and stops IPOPT (returns 1, status
    ``User_Requested_Stop``) once ``deadline`` (``time.perf_counter()`` value) has passed. It never
    changes an iterate, so a solve that ends before the deadline is the same with or without it.
    """

    def __init__(self, nw, ng, np_):
        ca.Callback.__init__(self)
        self.nw, self.ng, self.np_ = nw, ng, np_
        self.sink, self.label = None, "ocp"
        self.deadline = None
        self.lbg = self.ubg = None
        self.it = 0
        self.stopped = False
        self.construct("ocp_monitor", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        n = ca.nlpsol_out(i)
        if n in ("f",):
            return ca.Sparsity.scalar()
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nw)
        if n in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity.dense(self.np_)

    def eval(self, arg):
        self.it += 1
        if self.sink is not None:
            g = np.array(arg[ca.nlpsol_out().index("g")]).ravel()
            inf = float(max(np.max(self.lbg - g, initial=0.0), np.max(g - self.ubg, initial=0.0)))
            self.sink(f"{self.label} iter {self.it:4d}  objective {float(arg[1]):+.6e}  inf_pr {inf:.2e}")
        if self.deadline is not None and time.perf_counter() > self.deadline:
            self.stopped = True
            return [1]
        return [0]


class Transcription:
    """Scaled multiple-shooting NLP of ``x_dot = ode(x, u)`` on a fixed horizon.

    Parameters
    ----------
    ode : casadi.Function
        ``ode(x[nx], u[nu]) -> x_dot`` (SX-expandable).
    horizon : float
        T, s.
    intervals : int
        N, number of control intervals.
    substeps : int
        RK4 sub-steps per interval, M.
    x_scale : (nx,) array
        Typical magnitude of each state (scaled variable ``xs = x / x_scale``).
    cost : callable
        ``cost(X, U, E, P, h) -> SX scalar`` with ``X`` a list of N+1 unscaled state SX vectors,
        ``U`` a list of N control SX vectors, ``E`` the extra variables (SX) and ``P`` parameters.
    constraints : callable, optional
        ``constraints(X, U, E, P, h) -> SX column`` of further constraints; their bounds are
        passed to :meth:`solve`.
    n_extra : int
        Number of extra scalar decision variables.
    n_params : int
        Number of NLP parameters ``P``.
    jit : bool
        Compile the per-interval functions with gcc (cached); falls back to the VM.
    cache_dir : str or Path, optional
        Folder of the compiled libraries (default :func:`relaxhover.jit.default_cache_dir`).

    Notes
    -----
    The constructor is one function because it builds one symbolic graph: the NLP, its block-assembled
    Jacobian and its Hessian all share the same decision and parameter symbols and interval maps.
    """

    def __init__(
        self,
        ode: ca.Function,
        horizon: float,
        intervals: int,
        substeps: int,
        x_scale,
        cost,
        constraints=None,
        n_extra: int = 0,
        n_params: int = 0,
        jit: bool = True,
        cache_dir=None,
    ):
        t0 = time.perf_counter()
        if not horizon > 0:
            raise InputError(f"horizon must be > 0 s, got {horizon}")
        if intervals < 1 or substeps < 1:
            raise InputError("intervals and substeps must be >= 1")
        self.nx, self.nu = ode.size1_in(0), ode.size1_in(1)
        self.N, self.T, self.M = int(intervals), float(horizon), int(substeps)
        self.h = self.T / self.N
        self.n_extra, self.n_params = int(n_extra), int(n_params)
        self.x_scale = np.asarray(x_scale, dtype=float).reshape(self.nx)
        nx, nu, N = self.nx, self.nu, self.N
        nb = nx + nu
        self.nw = N * nb + nx + self.n_extra
        self.jit_info = self._interval_functions(ode, jit, cache_dir)

        # ---- symbolic NLP in MX, dynamics through the mapped interval functions
        w = ca.MX.sym("w", self.nw)
        p = ca.MX.sym("p", self.n_params)
        xu = ca.reshape(w[: N * nb], nb, N)
        xs = xu[:nx, :]
        us = xu[nx:, :]
        xs_last = w[N * nb : N * nb + nx]
        xs_next = ca.horzcat(xs[:, 1:], xs_last)
        hcol = ca.DM.ones(1, N) * self.h
        # the compiled interval map (IPOPT's derivatives come from the jac_g / hess_lag callbacks below)
        g_dyn = ca.vec(self._fdyn.map(N)(xs, us, hcol) - xs_next)

        # ---- the rest (objective + other constraints) as one SX function of w
        ws = ca.SX.sym("w", self.nw)
        ps = ca.SX.sym("p", self.n_params)
        sc = ca.DM(self.x_scale)
        X = [ws[k * nb : k * nb + nx] * sc for k in range(N)] + [ws[N * nb : N * nb + nx] * sc]
        U = [ws[k * nb + nx : (k + 1) * nb] for k in range(N)]
        E = ws[N * nb + nx :]
        f_sx = cost(X, U, E, ps, self.h)
        g_sx = constraints(X, U, E, ps, self.h) if constraints is not None else ca.SX(0, 1)
        self.ng_rest = int(g_sx.shape[0])
        lam_f = ca.SX.sym("lam_f")
        lam_r = ca.SX.sym("lam_r", self.ng_rest)
        h_rest = ca.triu(ca.hessian(lam_f * f_sx + ca.dot(lam_r, g_sx), ws)[0])
        self._rest = ca.Function("rest", [ws, ps], [f_sx, g_sx])
        self._rest_jac = ca.Function("rest_jac", [ws, ps], [ca.jacobian(g_sx, ws)])
        self._rest_hes = ca.Function("rest_hes", [ws, ps, lam_f, lam_r], [h_rest])
        f_mx, g_rest = self._rest(w, p)
        g = ca.vertcat(g_dyn, g_rest)
        self.ng = int(g.shape[0])

        # ---- Jacobian of g: block-diagonal interval Jacobians, -I for xs_{k+1}, rest Jacobian
        jx, ju, _ = self._fjac.map(N)(xs, us, hcol, ca.MX(nx, N))
        jx, ju = ca.horzsplit(jx, nx), ca.horzsplit(ju, nu)
        jblocks = ca.diagcat(*[ca.horzcat(jx[k], ju[k]) for k in range(N)])
        j_dyn = ca.horzcat(jblocks, ca.MX(nx * N, nx + self.n_extra)) + ca.DM(self._shift_pattern())
        jac = ca.vertcat(j_dyn, self._rest_jac(w, p))
        jac_fun = ca.Function("jac_g", [w, p], [g, jac], ["x", "p"], ["g", "jac_g_x"])

        # ---- Hessian of the Lagrangian (upper triangle)
        lf = ca.MX.sym("lam_f")
        lg = ca.MX.sym("lam_g", self.ng)
        lam_dyn = ca.reshape(lg[: nx * N], nx, N)
        hb = self._fhes.map(N)(xs, us, hcol, lam_dyn)
        h_dyn = ca.diagcat(*ca.horzsplit(hb, nb), ca.MX(nx + self.n_extra, nx + self.n_extra))
        hess = h_dyn + self._rest_hes(w, p, lf, lg[nx * N :])
        hess_fun = ca.Function(
            "hess_lag", [w, p, lf, lg], [hess], ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]
        )
        self._nlp = {"x": w, "p": p, "f": f_mx, "g": g}
        self._derivs = {"jac_g": jac_fun, "hess_lag": hess_fun}
        self._solvers = {}
        self._monitor = _Monitor(self.nw, self.ng, self.n_params)
        #: Wall-time safety net (``time.perf_counter()`` value) or None; see :meth:`solve`.
        self.deadline = None
        self.build_s = time.perf_counter() - t0

    # ------------------------------------------------------------------ public functions
    @property
    def interval_function(self) -> ca.Function:
        """One control interval of the scaled dynamics, ``F(xs[nx], u[nu], h) -> xs_next[nx]``.

        ``xs = x / x_scale``; ``M`` RK4 sub-steps of ``h / M`` with ``u`` held, the function the shooting
        defects are built from (gcc-compiled when the transcription was built with ``jit``). Use
        ``interval_function.mapaccum(N)`` for an open-loop rollout on the NLP's own integrator.
        """
        return self._fdyn

    @property
    def constraint_function(self) -> ca.Function:
        """The constraint values as IPOPT's ``g`` callback evaluates them, ``g(w, p) -> [defects; rest]``."""
        return ca.Function("g", [self._nlp["x"], self._nlp["p"]], [self._nlp["g"]])

    @property
    def jac_g_function(self) -> ca.Function:
        """IPOPT's constraint Jacobian callback ``jac_g(x=w, p) -> (g, jac_g_x)`` (block-assembled, exact)."""
        return self._derivs["jac_g"]

    @property
    def hess_lag_function(self) -> ca.Function:
        """IPOPT's Hessian callback ``hess_lag(x=w, p, lam_f, lam_g) -> triu_hess_gamma_x_x`` (upper triangle)."""
        return self._derivs["hess_lag"]

    # ------------------------------------------------------------------ construction helpers
    def _interval_functions(self, ode, jit, cache_dir):
        # the sub-step chain rule pays off compiled; the VM evaluates the flat expressions faster
        fdyn, fjac, fhes = interval_functions(ode, self.x_scale, self.M, method=None if jit else "flat")
        info = {"jit": False, "compile_s": 0.0, "cached": True}
        if jit:
            # the interval map is part of the NLP graph, which CasADi differentiates once when it builds the
            # solver: its library also holds its Jacobian (the one the jac_g callback uses)
            fdyn, inf_d = compile_function(fdyn, cache_dir=cache_dir, flags=("-O1",), jacobian=fjac)
            fhes, inf_h = compile_function(fhes, cache_dir=cache_dir, flags=("-O1",))
            info["jit"] = bool(inf_d["jit"] and inf_h["jit"])
            info["compile_s"] = inf_d["compile_s"] + inf_h["compile_s"]
            info["cached"] = bool(inf_d["cached"] and inf_h["cached"])
            if inf_d["jit"]:
                fjac = fdyn.jacobian()
        self._fdyn, self._fjac, self._fhes = fdyn, fjac, fhes
        return info

    def _shift_pattern(self) -> ca.DM:
        """Constant part of the defect Jacobian: -1 at (k*nx+i, column of xs_{k+1, i})."""
        nx, nb, N = self.nx, self.nx + self.nu, self.N
        rows = np.arange(nx * N)
        k = rows // nx
        i = rows % nx
        cols = np.where(k < N - 1, (k + 1) * nb + i, N * nb + i)
        sp = ca.Sparsity.triplet(nx * N, self.nw, rows.tolist(), cols.tolist())
        return ca.DM(sp, -1.0)

    # ------------------------------------------------------------------ vector packing
    def pack(self, x, u, extra=None) -> np.ndarray:
        """Scaled decision vector from unscaled ``x (nx, N+1)``, ``u (nu, N)``, ``extra``.

        Parameters
        ----------
        x : (nx, N+1) array_like
            States on the grid, unscaled (the ODE's units).
        u : (nu, N) array_like
            Controls per interval (not scaled).
        extra : (n_extra,) array_like, optional
            The extra variables (default zeros).

        Returns
        -------
        (nw,) ndarray
            ``w = [xs_0, u_0, ..., xs_{N-1}, u_{N-1}, xs_N, e]`` with ``xs = x / x_scale`` (module docstring).
        """
        x = np.asarray(x, dtype=float).reshape(self.nx, self.N + 1)
        u = np.asarray(u, dtype=float).reshape(self.nu, self.N)
        xs = x / self.x_scale[:, None]
        body = np.vstack([xs[:, :-1], u]).T.ravel()
        e = np.zeros(self.n_extra) if extra is None else np.asarray(extra, dtype=float).ravel()
        return np.concatenate([body, xs[:, -1], e])

    def unpack(self, w):
        """Inverse of :meth:`pack`: ``(x, u, extra)`` unscaled."""
        w = np.asarray(w, dtype=float).ravel()
        nx, nb, N = self.nx, self.nx + self.nu, self.N
        blk = w[: N * nb].reshape(N, nb).T
        xs = np.hstack([blk[:nx, :], w[N * nb : N * nb + nx, None]])
        return xs * self.x_scale[:, None], blk[nx:, :].copy(), w[N * nb + nx :].copy()

    def bounds(self, x_lb, x_ub, u_lb, u_ub, e_lb=(), e_ub=()):
        """Scaled variable bounds from unscaled ``(nx, N+1)`` state and ``(nu, N)`` control bounds.

        Parameters
        ----------
        x_lb, x_ub : (nx,) or (nx, N+1) array_like
            Lower and upper state bounds, unscaled; a vector applies to every node.
        u_lb, u_ub : (nu,) or (nu, N) array_like
            Lower and upper control bounds; a vector applies to every interval.
        e_lb, e_ub : (n_extra,) array_like
            Bounds of the extra variables (ignored without extra variables).

        Returns
        -------
        lbw, ubw : (nw,) ndarray
            The bounds of the scaled decision vector (:meth:`pack` order).
        """
        lb = self.pack(
            np.broadcast_to(np.asarray(x_lb, float), (self.N + 1, self.nx)).T if np.ndim(x_lb) == 1 else x_lb,
            np.broadcast_to(np.asarray(u_lb, float), (self.N, self.nu)).T if np.ndim(u_lb) == 1 else u_lb,
            e_lb if self.n_extra else None,
        )
        ub = self.pack(
            np.broadcast_to(np.asarray(x_ub, float), (self.N + 1, self.nx)).T if np.ndim(x_ub) == 1 else x_ub,
            np.broadcast_to(np.asarray(u_ub, float), (self.N, self.nu)).T if np.ndim(u_ub) == 1 else u_ub,
            e_ub if self.n_extra else None,
        )
        return lb, ub

    # ------------------------------------------------------------------ solving
    def solver(self, ipopt_options: dict | None = None):
        """Return the IPOPT nlpsol (cached per option set); every instance carries the iteration monitor."""
        opts = {
            "ipopt.linear_solver": "mumps",
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": 1e-6,
            "ipopt.mu_strategy": "adaptive",
            "ipopt.max_iter": 1000,
            "print_time": False,
            "calc_lam_p": False,  # would need derivatives of the compiled interval functions
        }
        opts.update({"ipopt." + k if "." not in k else k: v for k, v in (ipopt_options or {}).items()})
        if "ipopt.max_wall_time" in opts or "ipopt.max_cpu_time" in opts:
            raise InputError(
                "IPOPT time limits make results depend on the machine load: cap by max_iter, and use "
                "Transcription.deadline as the safety net"
            )
        key = repr(sorted(opts.items()))
        if key not in self._solvers:
            o = dict(opts)
            o.update(self._derivs)
            o["iteration_callback"] = self._monitor
            self._solvers[key] = ca.nlpsol("ocp", "ipopt", self._nlp, o)
        return self._solvers[key]

    def solve(
        self,
        w0,
        lbw,
        ubw,
        lbg_rest,
        ubg_rest,
        p=(),
        lam_g0=None,
        lam_x0=None,
        ipopt_options=None,
        progress=None,
        label="ocp",
    ) -> NlpSolution:
        """One IPOPT solve, capped by ``max_iter`` only; the return status is checked (``success``).

        Parameters
        ----------
        w0 : (nw,) ndarray
            Initial guess of the scaled decision vector (:meth:`pack`).
        lbw, ubw : (nw,) ndarray
            Bounds of the scaled decision vector (:meth:`bounds`).
        lbg_rest, ubg_rest : (ng_rest,) array_like
            Bounds of the further constraints (the shooting defects are fixed to 0).
        p : (n_params,) array_like
            NLP parameters ``P``.
        lam_g0, lam_x0 : ndarray, optional
            Constraint and bound multipliers for a warm start.
        ipopt_options : dict, optional
            IPOPT options (:meth:`solver`).
        progress : callable, optional
            Receives one line per IPOPT iteration (label, iteration, objective, constraint violation).
        label : str
            Stage label of the progress lines and error messages.

        Returns
        -------
        NlpSolution
            The unscaled result; ``success`` if the IPOPT status is one of :data:`IPOPT_SUCCESS`.

        Raises
        ------
        WallTimeExceeded
            :attr:`deadline` has passed (before or during the solve). The safety net never returns a
            result, so which result a call returns does not depend on the machine load.
        SolverError
            IPOPT aborted (an evaluation error such as a NaN).
        """
        if self.deadline is not None and time.perf_counter() > self.deadline:
            raise WallTimeExceeded(f"{label}: wall-time safety net reached before the solve")
        solver = self.solver(ipopt_options)
        mon = self._monitor
        mon.label, mon.sink, mon.deadline, mon.it, mon.stopped = label, progress, self.deadline, 0, False
        lbg = np.concatenate([np.zeros(self.nx * self.N), np.asarray(lbg_rest, float).ravel()])
        ubg = np.concatenate([np.zeros(self.nx * self.N), np.asarray(ubg_rest, float).ravel()])
        mon.lbg, mon.ubg = lbg, ubg
        args = {"x0": w0, "lbx": lbw, "ubx": ubw, "lbg": lbg, "ubg": ubg, "p": np.asarray(p, float)}
        if lam_g0 is not None:
            args["lam_g0"] = lam_g0
        if lam_x0 is not None:
            args["lam_x0"] = lam_x0
        t0 = time.perf_counter()
        try:
            sol = solver(**args)
        except RuntimeError as exc:  # evaluation errors (NaN) inside IPOPT
            raise SolverError(f"{label}: IPOPT aborted: {exc}") from None
        finally:
            mon.sink = None
        wall = time.perf_counter() - t0
        if mon.stopped:
            raise WallTimeExceeded(f"{label}: wall-time safety net reached after {mon.it} IPOPT iterations")
        st = solver.stats()
        status = str(st.get("return_status", "unknown"))
        wv = np.array(sol["x"]).ravel()
        x, u, e = self.unpack(wv)
        return NlpSolution(
            x=x,
            u=u,
            extra=e,
            w=wv,
            lam_g=np.array(sol["lam_g"]).ravel(),
            lam_x=np.array(sol["lam_x"]).ravel(),
            objective=float(sol["f"]),
            status=status,
            success=status in IPOPT_SUCCESS,
            iterations=int(st.get("iter_count", -1)),
            wall_s=wall,
        )

    def defects(self, w) -> np.ndarray:
        """Return the constraint vector ``g`` at ``w``: the scaled shooting defects, then the rest constraint values.

        The first ``nx N`` entries are the defects, interval by interval; the parameters are all 1.
        """
        g = np.array(self._derivs["jac_g"](w, np.ones(self.n_params))[0]).ravel()
        return g
