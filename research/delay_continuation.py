"""Continuation in the failure time (exploratory; not part of the package).

This was the ``delay`` initialization strategy of ``relaxhover ocp``. It never carried a case of the
convergence table in ``docs/ocp.md`` (where the LQR rollout and the state continuation failed, it stalled
or ran into the wall-time safety net), so it left the product.

Stage ``t_f`` solves the same OCP except that the failed rotors keep working (duty in ``[0, duty_max]``,
or ramped down from their initial duty with ``--ramp``) until ``t_f``; ``t_f`` goes from T (no failure
within the horizon; first guess :func:`spinup_guess`, kinematic only) to 0 (the real problem), each stage
warm-started from the last (:func:`ocp.initialization.bisecting_continuation`).

Observed on minnie (6 s horizon, 8-10 intervals per revolution, from the hover): ``delay`` reaches
t_f ~ 0.25 s with zero loss (the healthy rotors can climb before the failure) and then meets the steep,
non-monotonic region of the optimal loss near the non-spinning hover, like the state continuation, which
(paper sign) reaches alpha = 0.025 in 50 min with steps of 0.0025 while the physical sign stalls near
alpha = 0.2-0.27.

Run (from the repository root)::

    python research/delay_continuation.py --gyro-sign paper --quick --out delay.json
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from ocp.errors import OcpSolverError
from ocp.initialization import FINAL_IPOPT, STAGE_IPOPT, bisecting_continuation, slerp, solve_pair
from ocp.nlp import OcpNlp
from relaxhover.errors import SolverError

DELAY_SCHEDULE = (3.0, 2.5, 2.0, 1.6, 1.2, 0.9, 0.65, 0.45, 0.3, 0.2, 0.12, 0.06, 0.02, 0.0)


def delayed_failure_bound(nlp: OcpNlp, t_fail: float, ramp: bool = False) -> np.ndarray:
    """Upper duty bounds ``(nu, N)`` with the failed rotors working until ``t_fail`` (s), 0 after.

    Before ``t_fail`` a failed rotor may use ``[0, duty_max]`` (``ramp=False``) or, with ``ramp=True``, at
    most its initial steady duty times ``1 - t/t_fail`` (a ramped failure); ``t_fail <= 0`` is the real
    problem (:meth:`ocp.nlp.OcpNlp.failed_duty_bound`).
    """
    from relaxhover.plant import steady_duty

    veh = nlp.problem.vehicle
    ub = np.full((nlp.nu, nlp.N), veh.motor.duty_max)
    tk = nlp.t[:-1]
    hold = steady_duty(veh, nlp.problem.x0[nlp.lay.rotor_speed])
    for j in range(nlp.nu):
        if j in nlp.problem.working:
            continue
        if t_fail is None or t_fail <= 0:
            ub[j] = 0.0
        elif ramp:
            ub[j] = hold[j] * np.clip(1.0 - tk / t_fail, 0.0, 1.0)
        else:
            ub[j] = np.where(tk < t_fail - 1e-12, veh.motor.duty_max, 0.0)
    return ub


def spinup_guess(nlp: OcpNlp, t_ramp: float):
    """Smooth, kinematically plausible (not dynamically consistent) guess from ``problem.x0`` to the relaxed hover.

    A smoothstep ``a(t)`` rises from 0 to 1 over ``[0, t_ramp]``; the body rates are ``a Omega_eq``,
    the phase of the spin advances by ``|Omega_eq| * int a dt``, the attitude is the slerp from the
    level attitude (same heading) to the relaxed-hover attitude at that phase, rotor speeds blend from
    their initial values to the relaxed hover (failed rotors to 0), position stays at the origin.
    Duties are the steady duties of the guessed rotor speeds.
    """
    from relaxhover.frames import quat_from_dcm_np
    from relaxhover.plant import steady_duty

    pb, lay = nlp.problem, nlp.lay
    eq = pb.equilibrium
    t = nlp.t
    a = np.clip(t / t_ramp, 0.0, 1.0)
    a = a * a * (3 - 2 * a)
    phase = np.concatenate([[0.0], np.cumsum(0.5 * (a[1:] + a[:-1]) * np.diff(t))]) * eq.spin_rate
    x = np.zeros((nlp.nx, nlp.N + 1))
    w0 = pb.x0[lay.rotor_speed]
    for k in range(nlp.N + 1):
        xe = eq.plant_state(yaw=-phase[k])
        c, s_ = np.cos(-phase[k]), np.sin(-phase[k])
        q_level = quat_from_dcm_np(np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]]).T)
        x[lay.velocity_body, k] = a[k] * xe[lay.velocity_body]
        x[lay.omega_body, k] = a[k] * xe[lay.omega_body]
        x[lay.quaternion_bg, k] = slerp(q_level, xe[lay.quaternion_bg], a[k])
        x[lay.position_ned, k] = pb.x0[lay.position_ned]
        x[lay.rotor_speed, k] = (1 - a[k]) * w0 + a[k] * xe[lay.rotor_speed]
    u = steady_duty(pb.vehicle, x[lay.rotor_speed, :-1].T).T
    return x, np.clip(u, pb.vehicle.motor.duty_min, pb.vehicle.motor.duty_max)


def continue_delay(
    nlp: OcpNlp, schedule=None, min_step=0.005, ipopt=None, progress=None, penalty=10.0, on_stage=None, ramp=False
):
    """Continuation in the failure time (module docstring).

    Returns
    -------
    sol : NlpSolution
        Converged optimum of the real problem (failure at t = 0).
    stages : list of Stage
    """
    stages: list = []
    T = nlp.problem.horizon
    sched = [T] + [float(t) for t in (DELAY_SCHEDULE if schedule is None else schedule) if t < T]

    def stage(tf, cur):
        ub = delayed_failure_bound(nlp, tf, ramp=ramp)
        label = f"[delay t_f={tf:.3f} s]"
        opts = dict(FINAL_IPOPT if tf == 0.0 else STAGE_IPOPT, **(ipopt or {}))
        if cur is None:
            gx, gu = spinup_guess(nlp, 0.75 * T)
            return solve_pair(nlp, gx, gu, ub, None, opts, progress, label, penalty, stages, "delay", tf, True)
        return solve_pair(
            nlp,
            cur.x,
            cur.u,
            ub,
            None,
            opts,
            progress,
            label,
            penalty,
            stages,
            "delay",
            tf,
            False,
            lam=(cur.lam_g, cur.lam_x),
        )

    sol = bisecting_continuation(
        sched, stage, name="delay (t_f, s)", min_step=min_step, on_stage=on_stage, stages=stages
    )
    return sol, stages


def main(argv=None):
    """Command line (module docstring)."""
    from ocp.problem import make_problem
    from ocp.validate import validate
    from relaxhover.vehicle import load_vehicle

    ap = argparse.ArgumentParser(description="OCP from hover by continuation in the failure time")
    ap.add_argument("--gyro-sign", default="paper", choices=("physical", "paper"))
    ap.add_argument("--damping", type=float, default=0.0019)
    ap.add_argument("--horizon", type=float, default=6.0)
    ap.add_argument("--quick", action="store_true", help="8 intervals per revolution (else 10)")
    ap.add_argument("--ramp", action="store_true", help="ramp the failed rotors down instead of a switch")
    ap.add_argument("--out", default="/tmp/delay_continuation.json")
    a = ap.parse_args(argv)
    t0 = time.time()
    pb = make_problem(load_vehicle("minnie"), horizon=a.horizon, substeps=8, gyro_sign=a.gyro_sign,
                      damping=a.damping, intervals_per_rev=8.0 if a.quick else 10.0)  # fmt: skip
    nlp = OcpNlp(pb)
    row = {"gyro_sign": a.gyro_sign, "damping": a.damping, "horizon": a.horizon, "intervals": pb.intervals}
    stages = []
    try:
        sol, stages = continue_delay(nlp, progress=print, ramp=a.ramp)
        check = validate(pb, sol.x, sol.u)
        check.pop("states")
        row.update(converged=True, max_altitude_loss=nlp.max_altitude_loss(sol.x), resim_passed=check["passed"])
    except SolverError as exc:
        row.update(converged=False, error=str(exc))
        stages = exc.stages if isinstance(exc, OcpSolverError) else stages
    row.update(stages=[s.to_json() for s in stages], wall_s=time.time() - t0)
    with open(a.out, "w") as fh:
        json.dump(row, fh, indent=1)
    print(f"wrote {a.out}: " + (f"{row['max_altitude_loss']:.3f} m" if row["converged"] else row["error"]))


if __name__ == "__main__":
    main()
