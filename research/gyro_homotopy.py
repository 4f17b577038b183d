"""Rates-first spin-up, continued in the rotor gyro factor (exploratory; not part of the package).

This was the ``homotopy`` initialization strategy of ``relaxhover ocp``. It never reached the physical
gyro sign from rest (numbers below and in ``docs/ocp-from-hover.md``), so it left the product.

Run (from the repository root)::

    python research/gyro_homotopy.py check                         # the rate subsystem is the plant's
    python research/gyro_homotopy.py run --gyro-sign physical --horizon 6 --out homotopy.json
    python research/gyro_homotopy.py run --gyro-sign paper --solve   # then the OCP from its duty

The body-rate dynamics of the plant (Euler's equations with the rotor wrench, paper Eqs. 7-9) do not
depend on the attitude, velocity or position: the body rates ``Omega_b`` (FRD, rad/s) and the rotor speeds
(rad/s) form a closed subsystem with the duties as inputs. Integrated with the OCP's own RK4 step on the
OCP's own grid, its trajectory *is* the rate part of the full plant's rollout under the same duty, so a
duty that spins this subsystem up to the relaxed-hover rates is a dynamically consistent first guess for
the full OCP (it typically falls tens of metres with a tilted spin axis; the soft stages of
:func:`ocp.initialization.solve_pulse` fix that).

From the hover the spin-up is hard for the **physical** gyro sign (``docs/ocp-from-hover.md``: the rotor's
gyroscopic moment cancels the body precession at a yaw rate the spin-up must cross) and the pulse search
of :mod:`ocp.pulse` finds no profile, while for the **paper** sign it does. :func:`gyro_homotopy` tries to
connect the two:

1. a pulse profile of the same problem with the paper sign (gyro factor ``sigma = +1``);
2. the rates-only least-squares problem on the OCP grid (multiple shooting, exact Hessian, IPOPT):
   ``min  mean_{t_k >= t_tail} |(Omega_k, w_work,k) - target(sigma)|^2_scaled + mu sum |u_{k+1} - u_k|^2``
   with the duty in ``[duty_min, duty_max]`` and the failed rotors off from ``t = 0``; ``t_tail =
   tail_fraction * T``; the target is the blend of the paper and the problem's relaxed hovers;
3. ``sigma`` walked from +1 to the problem's gyro factor (-1 physical), each stage warm-started
   (primal and dual) from the last; a stage is accepted when the open-loop rollout of its duty holds the
   body rates within ``rate_tol`` (rms) of the target over the tail, else it is retried at half the step,
   down to ``min_step``; then the horizon grows (see :func:`gyro_homotopy`);
4. the final duty becomes a :class:`~ocp.pulse.PulseCandidate` for :func:`ocp.initialization.solve_pulse`.

Measured on minnie (physical sign, hover, rotor 1 left, step 10 ms, 4 RK4 sub-steps): the continuation
passes ``sigma = -0.1`` with a 4 s horizon (tail from 2 s) and fails at -0.2; with 8 s (tail from 4.8 s)
it reaches -0.45, with 10 s (tail from 7 s) -0.55: the spin-up takes longer as the rotor's gyroscopic
moment approaches its physical sign (a tumble, then a slow phase spinning about body x with the rotor
almost off, then a full-duty burst). This module on the quick OCP grid (14 ms, 8 sub-steps): -0.3 with
6 s, -0.4 with 10-16 s; no physical-sign spin-up found. See ``docs/ocp-from-hover.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import casadi as ca
import numpy as np

from ocp.problem import TripleFailureProblem, make_problem, state_scale
from ocp.pulse import PulseCandidate, pulse_candidates
from ocp.transcription import Transcription, WallTimeExceeded
from relaxhover.errors import SolverError
from relaxhover.plant import Plant, gyro_factor, rotational_dynamics

#: IPOPT options of the rates-only stages.
RATE_IPOPT = {"max_iter": 600, "tol": 1e-8, "acceptable_tol": 1e-6, "acceptable_iter": 10}
RATE_WARM = {
    "warm_start_init_point": "yes",
    "mu_init": 1e-4,
    "warm_start_bound_push": 1e-6,
    "warm_start_mult_bound_push": 1e-6,
}


def rate_ode(problem: TripleFailureProblem) -> ca.Function:
    """Rate subsystem with the gyro factor as a constant state: ``f(xr[4+n], u_work[m]) -> xr_dot``.

    ``xr = (p, q, r, w_1..w_n, sigma)``: body rates (FRD, rad/s), rotor speeds (rad/s) and the gyro factor
    ``sigma`` (``-1`` physical, ``+1`` paper; ``sigma_dot = 0``); the failed rotors get duty 0. The right
    side is the plant's (:class:`relaxhover.plant.Plant`) restricted to these states.
    """
    veh = problem.vehicle
    n = veh.n_rotors
    xr = ca.SX.sym("xr", 4 + n)
    uw = ca.SX.sym("u", len(problem.working))
    om_dot, w_dot, _ = rotational_dynamics(veh, xr[0:3], xr[3 : 3 + n], problem.full_duty(uw), sigma=xr[3 + n])
    return ca.Function("rate_ode", [xr, uw], [ca.vertcat(om_dot, w_dot, 0)], ["x", "u"], ["xdot"])


class RateSpinup:
    """The rates-only least-squares spin-up NLP of ``problem`` (module docstring, item 2), built once.

    A :class:`~ocp.transcription.Transcription` of :func:`rate_ode` on the OCP's grid and integrator
    (same ``h``, same RK4 sub-steps; exact block Hessian, interval functions compiled with gcc), the gyro
    factor fixed through the bound of its constant state at node 0, the target as NLP parameters.

    Parameters
    ----------
    problem : TripleFailureProblem
        Grid, integrator, initial state and working rotors are taken from it.
    tail_fraction : float
        The rates are fitted to the target over ``t >= tail_fraction * horizon``.
    smoothing : float
        Weight ``mu`` of the duty-rate term.
    """

    def __init__(
        self, problem: TripleFailureProblem, tail_fraction: float = 0.6, smoothing: float = 1e-3, jit: bool = True
    ):
        if not 0.0 < tail_fraction < 1.0:
            raise ValueError("tail_fraction must be in (0, 1)")
        self.problem = pb = problem
        lay = pb.plant.layout
        n, m, N = pb.vehicle.n_rotors, len(pb.working), pb.intervals
        self.n, self.m, self.N = n, m, N
        sc_full = state_scale(n)
        self.scale = np.concatenate([sc_full[lay.omega_body], sc_full[lay.rotor_speed], [1.0]])
        self.x0 = np.concatenate([pb.x0[lay.omega_body], pb.x0[lay.rotor_speed]])
        self.k_tail = k_tail = min(int(round(tail_fraction * N)), N)
        rows = [0, 1, 2] + [3 + j for j in pb.working]
        tsc = ca.DM(self.scale[rows])

        def cost(X, U, E, P, h):
            err = sum(ca.sumsqr((X[k][rows] - P) / tsc) for k in range(k_tail, N + 1))
            reg = sum(ca.sumsqr(U[k + 1] - U[k]) for k in range(N - 1))
            return 100.0 * err / (N + 1 - k_tail) + smoothing * reg

        self.tr = Transcription(rate_ode(pb), pb.horizon, N, pb.substeps, self.scale, cost, n_params=len(rows), jit=jit)
        self.duty_bounds = (pb.vehicle.motor.duty_min, pb.vehicle.motor.duty_max)
        self._roll = self.tr.interval_function.mapaccum(N)

    def rollout(self, u, sigma: float) -> np.ndarray:
        """Rate-subsystem trajectory ``(4+n, N+1)`` (last row sigma) under the working duties ``u`` (m, N)."""
        x0 = np.concatenate([self.x0, [sigma]]) / self.scale
        xs = np.array(self._roll(x0, u, self.tr.h))
        return np.hstack([x0[:, None], xs]) * self.scale[:, None]

    def tail_rms(self, xr, target) -> float:
        """RMS of the body-rate error (rad/s) over the fitted tail."""
        e = xr[0:3, self.k_tail :] - np.asarray(target)[0:3, None]
        return float(np.sqrt(np.mean(e**2)))

    def solve(self, sigma: float, target, xr, u, lam=None, ipopt=None) -> dict:
        """One stage: fit the tail to ``target`` (Omega and working rotor speeds) at gyro factor ``sigma``.

        Returns a dict with ``success`` (IPOPT converged), ``status``, ``iterations``, ``wall_s``, ``xr``,
        ``u`` and ``lam`` (for the next warm start).
        """
        tr, N, nr = self.tr, self.N, 4 + self.n
        xr = np.array(xr, float)
        xr[-1] = sigma
        lbx = np.full((nr, N + 1), -np.inf)
        ubx = np.full((nr, N + 1), np.inf)
        # the initial state and the gyro factor fixed at node 0; the constant-state dynamics carry sigma on
        # (fixing it at every node would leave defect rows without free variables)
        lbx[:, 0] = ubx[:, 0] = np.concatenate([self.x0, [sigma]])
        lbw, ubw = tr.bounds(lbx, ubx, np.full(self.m, self.duty_bounds[0]), np.full(self.m, self.duty_bounds[1]))
        opts = dict(RATE_IPOPT, **(ipopt or {}))
        kw = {}
        if lam is not None:
            opts.update(RATE_WARM)
            kw = {"lam_g0": lam[0], "lam_x0": lam[1]}
        s = tr.solve(
            tr.pack(xr, u), lbw, ubw, [], [], p=np.asarray(target, float), ipopt_options=opts, label="[homotopy]", **kw
        )
        return {
            "success": s.success,
            "status": s.status,
            "iterations": s.iterations,
            "wall_s": s.wall_s,
            "xr": s.x,
            "u": s.u,
            "lam": (s.lam_g, s.lam_x),
        }


def _paper_problem(problem: TripleFailureProblem) -> TripleFailureProblem:
    from relaxhover.equilibrium import solve_equilibrium

    eq = solve_equilibrium(problem.vehicle, failed=problem.failed, gyro_sign="paper")
    if not eq.exists or not eq.feasible:
        raise SolverError("homotopy strategy: no relaxed hover with the paper gyro sign to start from")
    return dataclasses.replace(problem, plant=Plant(problem.vehicle, gyro_sign="paper"), equilibrium=eq)


def _target(eq, working) -> np.ndarray:
    return np.concatenate([np.asarray(eq.omega_body, float), np.asarray(eq.rotor_speed, float)[list(working)]])


def _truncated(problem: TripleFailureProblem, n: int) -> TripleFailureProblem:
    """Return the first ``n`` intervals of ``problem`` (same step ``h``) as a problem of its own."""
    if n == problem.intervals:
        return problem
    return dataclasses.replace(problem, horizon=n * problem.h, intervals=int(n))


def gyro_homotopy(
    problem: TripleFailureProblem,
    tail_fraction: float = 0.7,
    rate_tol: float = 1.0,
    first_step: float = 0.1,
    min_step: float = 1.0 / 64,
    first_horizon: float = 6.0,
    horizon_step: float = 2.0,
    samples: int = 8000,
    seed: int = 0,
    progress=None,
    time_budget: float | None = None,
    stages: list | None = None,
) -> PulseCandidate:
    """Spin-up duty of ``problem`` by the rates-first gyro-factor homotopy (module docstring).

    The continuation starts on the first ``first_horizon`` seconds of the problem's grid (a short
    horizon keeps the chaotic tumble of the first stages tractable). When it stalls, the horizon grows by
    ``horizon_step`` (up to the problem's): the last converged duty is extended with the relaxed-hover
    duty (so it still holds the rates over the later tail) and the walk in ``sigma`` resumes.

    Parameters
    ----------
    problem : TripleFailureProblem
    tail_fraction : float
        The body rates must sit at the relaxed hover's from ``tail_fraction * horizon`` on.
    rate_tol : float
        A stage is accepted when the body-rate rms over the tail is at most this (rad/s).
    first_step, min_step : float
        Initial and smallest step in the gyro factor.
    first_horizon, horizon_step : float
        Horizon ladder, s.
    samples, seed : int
        Pulse search of the paper-sign start (:func:`ocp.pulse.pulse_candidates`).
    time_budget : float, optional
        Wall-time safety net (s) of the whole continuation: checked between stages, raises
        :class:`~ocp.transcription.WallTimeExceeded` (stages are capped by iterations only).
    stages : list, optional
        Receives one record per stage (``kind="gyro"``, ``value=sigma``, ``horizon``).

    Returns
    -------
    PulseCandidate
        ``duty`` (working rotors, on the OCP grid), ``family="gyro-homotopy"``, ``rate_error`` (rad/s,
        |Omega(T) - Omega_eq|), ``params`` (the sigma path and the horizons used); a guess for
        :func:`ocp.initialization.solve_pulse`.

    Raises
    ------
    SolverError
        No paper-sign pulse profile, or the continuation from every profile (up to 3) stalls at the full
        horizon (the message says at which sigma).
    """
    stages = [] if stages is None else stages
    t_start = time.perf_counter()
    sigma_end = gyro_factor(problem.plant.gyro_sign)
    h, n_full = problem.h, problem.intervals
    ladder = [min(n_full, int(round(first_horizon / h)))]
    while ladder[-1] < n_full:
        ladder.append(min(n_full, ladder[-1] + max(1, int(round(horizon_step / h)))))
    pb = _truncated(problem, ladder[0])
    paper = _paper_problem(pb)
    cands = pulse_candidates(paper, samples=samples, seed=seed, max_keep=3, progress=progress)
    if not cands:
        raise SolverError(f"homotopy strategy: no paper-sign spin-up profile among {samples} pulse profiles")
    rs0 = RateSpinup(pb, tail_fraction=tail_fraction)  # level-0 NLP, shared by the profiles
    t_paper, t_end = _target(paper.equilibrium, problem.working), _target(problem.equilibrium, problem.working)
    u_eq = np.asarray(problem.equilibrium.duty, float)[list(problem.working)]

    def target(sig):
        a = 0.0 if sigma_end == 1.0 else (1.0 - sig) / (1.0 - sigma_end)
        return (1 - a) * t_paper + a * t_end

    def budget():
        # safety net only: stop with an error, never with a different result (stages are capped by max_iter)
        if time_budget is not None and time.perf_counter() - t_start > time_budget:
            raise WallTimeExceeded(
                f"homotopy strategy: wall-time safety net of {time_budget:.0f} s reached at sigma {cur_sig:+.3f}"
            )
        return {}

    def record(sig, status, ok, it, wall, rms):
        stages.append(
            {
                "kind": "gyro",
                "value": float(sig),
                "hard": False,
                "status": status,
                "success": bool(ok),
                "iterations": int(it),
                "wall_s": round(wall, 3),
                "tail_rate_rms": float(rms),
                "horizon": round(pb.horizon, 4),
            }
        )
        if progress is not None:
            progress(
                f"[homotopy sigma={sig:+.3f} T={pb.horizon:.2f} s] {status}, {it} it, {wall:.1f} s, "
                f"tail rate rms {rms:.3f} rad/s"
            )

    def run(sig, xr, u, lam):
        # a stage is judged by the open-loop rollout of its duty (dynamically consistent by construction),
        # so an iterate that holds the rates although IPOPT stopped early still serves as a guess
        r = rs.solve(sig, target(sig), xr, u, lam=lam, ipopt=budget())
        roll = rs.rollout(r["u"], sig)
        rms = rs.tail_rms(roll, target(sig))
        ok = bool(np.isfinite(rms) and rms <= rate_tol)
        record(sig, r["status"], ok, r["iterations"], r["wall_s"], rms)
        r.update(xr=roll, tail_rms=rms, lam=r["lam"] if r["success"] else None)
        return ok, r

    stalls = []
    for k, cand in enumerate(cands):  # each paper-sign profile in turn until one walk reaches sigma_end
        level, pb, rs = 0, _truncated(problem, ladder[0]), rs0
        cur_sig = 1.0
        u0 = np.asarray(cand.duty, float)
        xr0 = rs.rollout(u0, 1.0)
        rms0 = rs.tail_rms(xr0, t_paper)
        cur = None
        if rms0 <= rate_tol:
            cur = {"xr": xr0, "u": u0, "lam": None}
            record(1.0, "pulse profile", True, 0, 0.0, rms0)
        else:
            ok, r = run(1.0, xr0, u0, None)
            cur = r if ok else None
        if cur is None:
            stalls.append(f"profile {k + 1}: its rates do not hold the relaxed hover's over the tail")
            continue
        path = [1.0]
        step = first_step
        try:
            while True:
                if cur_sig > sigma_end:
                    sig = max(sigma_end, cur_sig - step)
                    ok, r = run(sig, cur["xr"], cur["u"], cur["lam"])
                    if ok:
                        cur, cur_sig = r, sig
                        path.append(sig)
                        step = min(first_step, 1.5 * step)
                        continue
                    step /= 2
                    if step >= min_step:
                        continue
                    if level == len(ladder) - 1:
                        raise _Stall(
                            f"profile {k + 1} stalls at gyro factor {sig:+.3f} (last converged "
                            f"{cur_sig:+.3f}, tail rate rms {r['tail_rms']:.2f} rad/s)"
                        )
                elif level == len(ladder) - 1:
                    break
                # extend the horizon: the converged duty, then the relaxed-hover duty
                level += 1
                pb = _truncated(problem, ladder[level])
                rs = RateSpinup(pb, tail_fraction=tail_fraction)
                u = np.hstack([cur["u"], np.tile(u_eq[:, None], (1, ladder[level] - cur["u"].shape[1]))])
                xr = rs.rollout(u, cur_sig)
                rms = rs.tail_rms(xr, target(cur_sig))
                cur = {"xr": xr, "u": u, "lam": None}
                record(cur_sig, "horizon extended", rms <= rate_tol, 0, 0.0, rms)
                # re-solve at the same sigma on the longer horizon: a converged point with multipliers
                ok, r = run(cur_sig, xr, u, None)
                if ok:
                    cur = r
                elif rms > rate_tol:
                    raise _Stall(
                        f"profile {k + 1}: extending the horizon to {pb.horizon:.2f} s lost the spin-up "
                        f"at gyro factor {cur_sig:+.3f}"
                    )
                step = first_step / 2
        except _Stall as exc:
            stalls.append(str(exc))
            continue
        om_T = cur["xr"][0:3, -1]
        err = float(np.linalg.norm(om_T - np.asarray(problem.equilibrium.omega_body)))
        return PulseCandidate(
            duty=cur["u"],
            dt=problem.h,
            rate_error=err,
            family="gyro-homotopy",
            params={
                "sigma_path": [round(s_, 4) for s_ in path],
                "tail_fraction": tail_fraction,
                "horizons_s": [round(n * h, 3) for n in ladder[: level + 1]],
                "paper_profile": cand.params,
            },
        )
    raise SolverError(
        f"homotopy strategy: the rates-only spin-up stalls with the rates held from "
        f"t = {tail_fraction * problem.horizon:.2f} s ({'; '.join(stalls)}); a longer --horizon "
        f"may help"
    )


class _Stall(Exception):
    """One profile's walk in the gyro factor stopped (message: where)."""


# ------------------------------------------------------------------ checks (were tests of the package)
def check(vehicle="minnie") -> dict:
    """Invariants of the rate subsystem; raises AssertionError when one fails, returns the worst errors.

    1. ``rate_ode`` at sigma = -1 / +1 reproduces the full plant's body-rate and rotor-speed derivatives
       (they do not depend on attitude, velocity or position);
    2. the gyro moment is linear in sigma: ``f(sigma) = (1 - a) f(+1) + a f(-1)``, ``a = (1 - sigma) / 2``;
    3. the rates-only rollout on the OCP grid is the rate part of the full plant's rollout (same RK4, h).
    """
    from relaxhover.vehicle import load_vehicle

    veh = load_vehicle(vehicle)
    out = {}
    worst = 0.0
    for sign, sigma in (("physical", -1.0), ("paper", 1.0)):
        pb = make_problem(veh, horizon=2.0, gyro_sign=sign)
        lay = Plant(veh, sign).layout
        f_full, f_rate = Plant(veh, sign).f, rate_ode(pb)
        rng = np.random.default_rng(3)
        for _ in range(5):
            x = rng.normal(size=lay.nx)
            x[lay.quaternion_bg] /= np.linalg.norm(x[lay.quaternion_bg])
            x[lay.omega_body] *= 60.0
            x[lay.rotor_speed] = rng.uniform(0, 3000, veh.n_rotors)
            uw = rng.uniform(0, 1, len(pb.working))
            u = np.zeros(veh.n_rotors)
            u[list(pb.working)] = uw
            full = np.array(f_full(x, u)).ravel()
            xr = np.concatenate([x[lay.omega_body], x[lay.rotor_speed], [sigma]])
            rate = np.array(f_rate(xr, uw)).ravel()
            want = np.concatenate([full[lay.omega_body], full[lay.rotor_speed], [0.0]])
            np.testing.assert_allclose(rate, want, rtol=1e-12, atol=1e-9)
            worst = max(worst, float(np.max(np.abs(rate - want))))
    out["rate_ode_vs_plant"] = worst
    pb = make_problem(veh, horizon=2.0)
    f = rate_ode(pb)
    xr = np.array([20.0, -35.0, -12.0, 2100.0, 300.0, 250.0, 280.0, 0.0])
    u = np.array([0.7])
    fp = np.array(f(np.r_[xr[:-1], 1.0], u)).ravel()
    fm = np.array(f(np.r_[xr[:-1], -1.0], u)).ravel()
    for s_ in (-0.5, 0.0, 0.3):
        a = (1 - s_) / 2
        np.testing.assert_allclose(
            np.array(f(np.r_[xr[:-1], s_], u)).ravel(), (1 - a) * fp + a * fm, rtol=1e-12, atol=1e-9
        )
    pb = make_problem(veh, horizon=1.0, substeps=4, gyro_sign="physical")
    rs = RateSpinup(pb, jit=False)
    N = pb.intervals
    u = np.where(np.arange(N) < N // 3, 1.0, 0.3)[None, :]
    xr = rs.rollout(u, -1.0)
    lay = pb.plant.layout
    uf = np.zeros((veh.n_rotors, N))
    uf[list(pb.working)] = u
    xs = np.array(pb.plant.rk4(pb.h, pb.substeps).mapaccum(N)(pb.x0, uf))
    assert np.abs(xs[lay.omega_body]).max() > 50.0  # it does tumble
    np.testing.assert_allclose(xr[0:3, 1:], xs[lay.omega_body], rtol=1e-9, atol=1e-7)
    out["rate_rollout_vs_plant"] = float(np.max(np.abs(xr[0:3, 1:] - xs[lay.omega_body])))
    return out


def main(argv=None):
    """Command line (module docstring)."""
    ap = argparse.ArgumentParser(description="rates-first spin-up continued in the gyro factor")
    ap.add_argument("mode", choices=("check", "run"))
    ap.add_argument("--gyro-sign", default="physical", choices=("physical", "paper"))
    ap.add_argument("--damping", type=float, default=None)
    ap.add_argument("--horizon", type=float, default=6.0)
    ap.add_argument("--tail-fraction", type=float, default=0.7)
    ap.add_argument("--min-step", type=float, default=1.0 / 64)
    ap.add_argument("--solve", action="store_true", help="then solve the OCP from the duty (soft, hard stages)")
    ap.add_argument("--out", default="/tmp/gyro_homotopy.json")
    a = ap.parse_args(argv)
    if a.mode == "check":
        print(json.dumps(check(), indent=1))
        return
    from relaxhover.vehicle import load_vehicle

    t0 = time.time()
    pb = make_problem(load_vehicle("minnie"), horizon=a.horizon, substeps=2, gyro_sign=a.gyro_sign,
                      damping=a.damping, intervals_per_rev=8)  # fmt: skip
    stages = []
    row = {"gyro_sign": a.gyro_sign, "damping": a.damping, "horizon": a.horizon}
    try:
        cand = gyro_homotopy(pb, tail_fraction=a.tail_fraction, min_step=a.min_step, stages=stages, progress=print)
        row.update(found=True, rate_error=cand.rate_error, params=cand.params)
        if a.solve:
            from ocp.initialization import solve_pulse
            from ocp.nlp import OcpNlp

            nlp = OcpNlp(pb)
            sol, st = solve_pulse(nlp, cand, progress=print, label="[homotopy]")
            row.update(ocp_status=sol.status, max_altitude_loss=nlp.max_altitude_loss(sol.x))
    except SolverError as exc:
        row.update(found=False, error=str(exc))
    row.update(stages=stages, wall_s=time.time() - t0)
    with open(a.out, "w") as fh:
        json.dump(row, fh, indent=1)
    print(f"wrote {a.out}: {'found' if row['found'] else row['error']}")


if __name__ == "__main__":
    main()
