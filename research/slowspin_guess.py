"""Hold-ramp-then-LQR first guesses for the triple-failure OCP from a slowly spinning state.

Question: from the physical-sign slow-spin states of the convergence table (minnie, motor 3 fails while
the vehicle spins at |r| ~ 6-17 rad/s after the double failure (2, 4)), the relaxed-hover LQR alone does
not spin the vehicle up (its basin needs |r| >~ 17-20 rad/s, ``docs/lqr.md``). Does an open-loop duty
schedule of rotor 1 that first *lowers* the rotor speed (so that the rotor resonance
``r_res = -J w / (I_z - I)`` moves inside the current yaw rate and the forced (p, q) sits on the side
where ``(I_xx - I_yy) p q`` adds negative yaw torque), then ramps the duty up along the stable steady-spin
branch (``analysis.spinup.family``), hand the vehicle to the LQR inside its basin?

The guess, on the OCP's own grid and integrator (piecewise-constant duty, ``substeps`` RK4 steps):

* ``[0, t_a)``: duty ``d_a`` held;
* ``[t_a, t_a + t_b)``: linear ramp from ``d_a`` to ``d_b``;
* ``[t_a + t_b, t_sw)``: ``d_b`` held, ``t_sw = t_a + t_b + t_c``;
* from ``t_sw``: the relaxed-hover LQR (:class:`relaxhover.control.LqrController`) holding the position
  of the switch instant.

A batch of such schedules is rolled out in one mapped CasADi call; a schedule is accepted when the
rollout is in the target regime over the last second (:meth:`LqrController.near_target`, the acceptance
rule of ``ocp.warmstart``), and the accepted one with the least max altitude loss is the guess.

Also here: :func:`pulse_lqr_search` (random pulses of up to ``t_max``, then the LQR), :func:`lqr_limit_scan` (the
LQR with other ``ErrorLimits``) and :func:`beam_then_lqr` (a beam search over held duties, every kept state
tested by the LQR; :func:`beam_guess` turns the best passing state into a first guess). The OCP is solved from
a guess with public APIs (:func:`solve_from_guess`): soft stages with the given terminal weights (each warm from
the last), the hard stage (optionally warm-started primal-dual), the fine re-simulation check
(``ocp.validate.validate``) and, where it fails, the validation-driven refinement of
``ocp.solve_triple_failure`` (``ocp.initialization.refine``). Findings: only the beam search found a
recoverable state (from the delay 1 s state; solved with soft weights 10, 100, 1000 and a warm hard stage).

Run from the repository root, e.g.
``python research/slowspin_guess.py --case "delay 0.5 s" --search-only`` or
``python research/slowspin_guess.py --case "delay 0.5 s" --solve``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

#: Default search grid of the schedule parameters (duty, duty, s, s, s).
GRID = {
    "d_a": (0.0, 0.1, 0.2, 0.3, 0.45),
    "t_a": (0.0, 0.25, 0.5, 1.0, 1.5),
    "d_b": (0.66, 0.8, 1.0),
    "t_b": (0.0, 0.5, 1.0, 2.0),
    "t_c": (0.0, 0.5, 1.0),
}


def build_problem(case_name, horizon=6.0, sign="physical", quick=True):
    """Return ``(problem, x0)`` of a table case (``benchmarks/bench_ocp.py``) on the quick/default grid."""
    from bench_ocp import initial_state, table_cases

    from ocp import DEFAULTS, QUICK
    from ocp.problem import make_problem
    from relaxhover.vehicle import load_vehicle

    case = next(c for c in table_cases((sign,)) if c[0] == case_name)
    _, vehicle, g, gam, recipe = case
    x0 = initial_state(vehicle, g, gam, recipe)
    cfg = QUICK if quick else DEFAULTS
    pb = make_problem(load_vehicle(vehicle), failed=(2, 3, 4), horizon=horizon, substeps=cfg["substeps"],
                      gyro_sign=g, damping=gam, x0=x0, intervals_per_rev=cfg["intervals_per_rev"])  # fmt: skip
    return pb, x0


def batch_rollout(pb, ctrl, params, jit=True):
    """Roll out the hold-ramp-LQR schedules ``params (n, 5)`` = (d_a, t_a, d_b, t_b, t_c).

    Returns the states ``(n, nx, N+1)`` on the OCP grid and the duties ``(n, nu, N)``.
    """
    pl = pb.plant
    lay = pl.layout
    nx = pl.nx
    x = ca.SX.sym("x", nx)
    sref = ca.SX.sym("s", 3)
    t = ca.SX.sym("t")
    p = ca.SX.sym("p", 5)
    d_a, t_a, d_b, t_b, t_c = (p[i] for i in range(5))
    ramp = ca.if_else(t_b > 0, ca.fmin(ca.fmax((t - t_a) / ca.fmax(t_b, 1e-9), 0), 1), 1)
    u_open = ca.if_else(t < t_a, d_a, d_a + (d_b - d_a) * ramp)
    t_sw = t_a + t_b + t_c
    on = t >= t_sw - 1e-9
    # the LQR holds the position of the switch instant: the reference tracks the position until then
    s_new = ca.if_else(on, sref, x[lay.position_ned])
    u_lqr = ca.fmin(ctrl.law_with_reference(x, s_new), ca.DM(np.where(np.isin(range(pl.n_rotors), pb.working),
                                                                        np.inf, 0.0)))  # fmt: skip
    u_o = pb.full_duty(ca.repmat(u_open, len(pb.working), 1))
    u = ca.if_else(on, u_lqr, u_o)
    from relaxhover.jit import rk4_interval

    xn = rk4_interval(pl.f, x, u, pb.h, pb.substeps)
    step = ca.Function("hold_lqr_step", [ca.vertcat(x, sref), t, p], [ca.vertcat(xn, s_new), u])
    if jit:
        from relaxhover.jit import compile_function

        step, _ = compile_function(step)
    xa0 = ca.MX.sym("xa0", nx + 3)
    tt = ca.MX.sym("tt", 1, pb.intervals)
    pp = ca.MX.sym("pp", 5)
    xs, us = step.mapaccum("hold_lqr", pb.intervals)(xa0, tt, ca.repmat(pp, 1, pb.intervals))
    roll = ca.Function("hold_lqr_roll", [xa0, tt, pp], [xs[:nx, :], us])
    n = len(params)
    xa = np.concatenate([pb.x0, pb.x0[lay.position_ned]])
    tk = np.linspace(0, pb.horizon, pb.intervals + 1)[:-1]
    xs_b, us_b = roll.map(n, "thread", 2)(np.tile(xa[:, None], (1, n)), np.tile(tk[None, :], (1, n)),
                                          np.asarray(params, float).T)  # fmt: skip
    xs_b = np.array(xs_b).reshape(nx, n, pb.intervals).transpose(1, 0, 2)
    us_b = np.array(us_b).reshape(pl.n_rotors, n, pb.intervals).transpose(1, 0, 2)
    x_all = np.concatenate([np.tile(pb.x0[None, :, None], (n, 1, 1)), xs_b], axis=2)
    return x_all, us_b


def evaluate(pb, ctrl, x_all, tail_s=1.0):
    """Per rollout: accepted (near the target over the last ``tail_s``), max altitude loss (m), max |Omega|."""
    lay = pb.plant.layout
    n_tail = max(1, int(np.ceil(tail_s / pb.h)))
    ok = np.all(ctrl.near_target(x_all[:, :, -n_tail:].transpose(0, 2, 1)), axis=1)
    iz = lay.position_ned.start + 2
    with np.errstate(invalid="ignore"):
        loss = np.nanmax(x_all[:, iz, :] - x_all[:, iz, :1], axis=1)
        spin = np.nanmax(np.linalg.norm(x_all[:, lay.omega_body, :], axis=1), axis=1)
    return ok & np.isfinite(loss), loss, spin


def search(pb, grid=None, limits=None, jit=True):
    """Roll out every schedule of ``grid`` (dict of parameter tuples); returns a list of dict rows, best first."""
    from relaxhover.control import LqrController
    from relaxhover.control.lqr import ErrorLimits

    ctrl = LqrController(vehicle=pb.vehicle, failed=pb.failed, gyro_sign=pb.plant.gyro_sign,
                         limits=ErrorLimits(**limits) if limits else None)  # fmt: skip
    g = GRID if grid is None else grid
    params = []
    for d_a, t_a, d_b, t_b, t_c in itertools.product(g["d_a"], g["t_a"], g["d_b"], g["t_b"], g["t_c"]):
        if t_a == 0 and d_a != g["d_a"][0]:
            continue  # no hold phase: d_a only sets the ramp start; keep one
        params.append((d_a, t_a, d_b, t_b, t_c))
    params = np.array(params)
    x_all, u_all = batch_rollout(pb, ctrl, params, jit=jit)
    ok, loss, spin = evaluate(pb, ctrl, x_all)
    rows = [{"params": dict(zip(("d_a", "t_a", "d_b", "t_b", "t_c"), map(float, params[i]), strict=True)),
             "reached": bool(ok[i]), "loss": float(loss[i]), "max_spin": float(spin[i]), "index": int(i)}
            for i in range(len(params))]  # fmt: skip
    rows.sort(key=lambda r: (not r["reached"], r["loss"] if r["reached"] else np.inf))
    return rows, (x_all, u_all, ctrl)


def solve_from_guess(pb, gx, gu, progress=None, jit=True, max_refine=2, penalty=10.0, nlp=None, warm_hard=False):
    """Soft stage then hard stage from ``(gx, gu)``, validation and refinement; returns a JSON-able row."""
    from ocp.initialization import FINAL_IPOPT, STAGE_IPOPT, refine
    from ocp.nlp import OcpNlp
    from ocp.problem import make_problem
    from ocp.validate import validate

    t0, c0 = time.perf_counter(), time.process_time()
    nlp = OcpNlp(pb, jit=jit) if nlp is None else nlp
    row = {"intervals": pb.intervals, "stages": []}
    pens = (penalty,) if np.isscalar(penalty) else tuple(penalty)
    lam = None
    for pen in pens:
        opts = dict(STAGE_IPOPT, max_iter=1000)
        s = nlp.solve(gx, gu, penalty=pen, hard=False, ipopt=opts, progress=progress, label=f"[soft {pen:g}]", lam=lam)
        ratio = float(np.max(np.abs(pb.terminal_residual_np(s.x[:, -1])) / pb.tolerance_vector()))
        row["stages"].append((f"soft {pen:g}", s.status, s.iterations, nlp.max_altitude_loss(s.x), ratio))
        if progress is not None:
            progress(
                f"soft {pen:g}: {s.status} {s.iterations} it loss {nlp.max_altitude_loss(s.x):.3f} ratio {ratio:.3g}"
            )
        if not s.success:
            row.update(converged=False, error=f"soft stage {pen:g} {s.status}")
            row.update(wall_s=time.perf_counter() - t0, cpu_s=time.process_time() - c0)
            return row, None
        gx, gu, lam = s.x, s.u, (s.lam_g, s.lam_x)
    if warm_hard:  # primal-dual warm start of the hard stage from the last soft stage (small initial barrier)
        from ocp.initialization import WARM

        h = nlp.solve(s.x, s.u, hard=True, ipopt=dict(FINAL_IPOPT, **WARM), progress=progress, label="[hard]",
                      lam=lam)  # fmt: skip
    else:
        h = nlp.solve(s.x, s.u, hard=True, ipopt=dict(FINAL_IPOPT), progress=progress, label="[hard]")
    row["stages"].append(("hard", h.status, h.iterations, nlp.max_altitude_loss(h.x)))
    if not h.success:
        row.update(converged=False, error=f"hard stage {h.status}")
        row.update(wall_s=time.perf_counter() - t0, cpu_s=time.process_time() - c0)
        return row, None
    sol = h
    check = validate(pb, sol.x, sol.u)
    n_ref = 0
    while not check["passed"] and n_ref < max_refine:
        rate = float(np.max(np.linalg.norm(sol.x[pb.plant.layout.omega_body], axis=0)))
        n_new = max(2 * pb.intervals, int(np.ceil(8 * pb.horizon * rate / (2 * np.pi))))
        pb2 = make_problem(pb.vehicle, failed=pb.failed, horizon=pb.horizon, intervals=n_new, substeps=pb.substeps,
                           gyro_sign=pb.plant.gyro_sign, x0=pb.x0)  # fmt: skip
        nlp2 = OcpNlp(pb2, jit=jit)
        s2 = refine(nlp2, nlp.t, sol.x, sol.u, progress=progress)
        n_ref += 1
        row["stages"].append(("refine", s2.status, s2.iterations, nlp2.max_altitude_loss(s2.x)))
        if not s2.success:
            break
        pb, nlp, sol = pb2, nlp2, s2
        check = validate(pb, sol.x, sol.u)
    check.pop("states")
    row.update(converged=True, passed=bool(check["passed"]), loss=nlp.max_altitude_loss(sol.x),
               resim_loss=check["resim_max_altitude_loss"], resim_ratio=check["resim_terminal_ratio"],
               intervals=pb.intervals, iterations=int(sum(st[2] for st in row["stages"])))  # fmt: skip
    row.update(wall_s=time.perf_counter() - t0, cpu_s=time.process_time() - c0)
    return row, (pb, sol)


def main(argv=None):
    """Search the schedules of one case; optionally solve the OCP from the best accepted one."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", required=True)
    ap.add_argument("--horizon", type=float, default=6.0)
    ap.add_argument("--grid", default=None, help="JSON dict overriding GRID entries")
    ap.add_argument("--yaw-limit", type=float, default=None, help="LQR ErrorLimits.yaw_rate, rad/s")
    ap.add_argument("--solve", action="store_true")
    ap.add_argument("--pick", type=int, default=0, help="solve from the k-th best accepted schedule")
    ap.add_argument("--top", type=int, default=10)
    ap.add_argument("--progress", action="store_true")
    ap.add_argument("--jsonl", default=None)
    ap.add_argument("--out", default=None, help="save the solution (npz) here")
    args = ap.parse_args(argv)
    t0, c0 = time.perf_counter(), time.process_time()
    pb, _ = build_problem(args.case, args.horizon)
    grid = dict(GRID, **json.loads(args.grid)) if args.grid else None
    limits = {"yaw_rate": args.yaw_limit} if args.yaw_limit else None
    rows, (x_all, u_all, _) = search(pb, grid, limits)
    n_ok = sum(r["reached"] for r in rows)
    search_s, search_cpu = time.perf_counter() - t0, time.process_time() - c0
    print(f"{args.case}: {len(rows)} schedules, {n_ok} reach the relaxed hover; search {search_s:.1f} s wall, "
          f"{search_cpu:.1f} s CPU, N = {pb.intervals}", flush=True)  # fmt: skip
    for r in rows[: args.top]:
        print(json.dumps(r))
    out = {"case": args.case, "horizon": args.horizon, "yaw_limit": args.yaw_limit, "n_schedules": len(rows),
           "n_reached": n_ok, "best": rows[0] if n_ok else None, "search_wall_s": search_s,
           "search_cpu_s": search_cpu}  # fmt: skip
    if args.solve and n_ok > args.pick:
        prog = None
        if args.progress:

            def prog(msg):
                if " iter " not in msg or msg.split(" iter ")[1].strip().split()[0].endswith("00"):
                    print(f"{time.perf_counter() - t0:7.1f} {msg}", file=sys.stderr, flush=True)

        best = rows[args.pick]
        i = best["index"]
        row, res = solve_from_guess(pb, x_all[i], u_all[i], progress=prog)
        out["solve"] = row
        out["picked"] = best
        if res is not None and args.out:
            pb2, sol = res
            np.savez(args.out, t=np.linspace(0, pb2.horizon, pb2.intervals + 1), x=sol.x, u=sol.u)
    out["wall_s"], out["cpu_s"] = time.perf_counter() - t0, time.process_time() - c0
    print(json.dumps(out), flush=True)
    if args.jsonl:
        with open(args.jsonl, "a") as f:
            f.write(json.dumps(out) + "\n")


if __name__ == "__main__":
    main()


def lqr_limit_scan(pb, yaw_limits=(3.0, 5.0, 10.0, 15.0, 25.0, 40.0, float("inf")),
                   tilts=(0.05, 0.15, 0.3, float("inf")), jit=False):  # fmt: skip
    """LQR rollouts (switch at t = 0) for every ``ErrorLimits(tilt, yaw_rate)`` pair; rows of reached/loss."""
    from relaxhover.control import LqrController
    from relaxhover.control.lqr import ErrorLimits

    out = []
    for yl in yaw_limits:
        for tl in tilts:
            ctrl = LqrController(vehicle=pb.vehicle, failed=pb.failed, gyro_sign=pb.plant.gyro_sign,
                                 limits=ErrorLimits(tilt=tl, yaw_rate=yl))  # fmt: skip
            x_all, _ = batch_rollout(pb, ctrl, np.array([[0.0, 0.0, 0.0, 0.0, 0.0]]), jit=jit)
            ok, loss, spin = evaluate(pb, ctrl, x_all)
            out.append({"yaw_limit": yl, "tilt_limit": tl, "reached": bool(ok[0]), "loss": float(loss[0]),
                        "max_spin": float(spin[0]), "final_rates": x_all[0, 3:6, -1].round(2).tolist()})  # fmt: skip
    return out


def draw_pulses(rng, n, h, n_work, t_max=1.0, seg_max=0.3):
    """A random open-loop duty sequence ``(n_work, n)`` and its switch time: 1-5 segments of 20-300 ms."""
    n_seg = int(rng.integers(1, 6))
    durs = rng.uniform(0.02, seg_max, n_seg)
    durs = durs * min(1.0, t_max / durs.sum())
    lev = rng.uniform(0.0, 1.0, (n_seg, n_work))
    if rng.uniform() < 0.5:
        lev = (lev > 0.5).astype(float)
    u = np.zeros((n_work, n))
    k = 0
    for d, lv in zip(durs, lev, strict=True):
        k2 = min(n, k + max(1, int(round(d / h))))
        u[:, k:k2] = lv[:, None]
        k = k2
    return u, k * h, {"durations_s": durs.tolist(), "levels": lev.tolist()}


def pulse_lqr_rollout(pb, ctrl, u_open, t_sw, jit=True):
    """Batch: open-loop duty ``u_open (n, n_work, N)`` before ``t_sw (n,)`` s, then the LQR (switch position)."""
    pl = pb.plant
    lay = pl.layout
    nx, nw = pl.nx, len(pb.working)
    x = ca.SX.sym("x", nx)
    sref = ca.SX.sym("s", 3)
    t = ca.SX.sym("t")
    uo = ca.SX.sym("uo", nw)
    tsw = ca.SX.sym("tsw")
    on = t >= tsw - 1e-9
    s_new = ca.if_else(on, sref, x[lay.position_ned])
    mask = ca.DM(np.where(np.isin(range(pl.n_rotors), pb.working), np.inf, 0.0))
    u = ca.if_else(on, ca.fmin(ctrl.law_with_reference(x, s_new), mask), pb.full_duty(uo))
    from relaxhover.jit import rk4_interval

    xn = rk4_interval(pl.f, x, u, pb.h, pb.substeps)
    step = ca.Function("pulse_lqr_step", [ca.vertcat(x, sref), t, uo, tsw], [ca.vertcat(xn, s_new), u])
    if jit:
        from relaxhover.jit import compile_function

        step, _ = compile_function(step)
    N = pb.intervals
    xa0 = ca.MX.sym("xa0", nx + 3)
    tt = ca.MX.sym("tt", 1, N)
    uu = ca.MX.sym("uu", nw, N)
    ts = ca.MX.sym("ts")
    xs, us = step.mapaccum("pulse_lqr", N)(xa0, tt, uu, ca.repmat(ts, 1, N))
    roll = ca.Function("pulse_lqr_roll", [xa0, tt, uu, ts], [xs[:nx, :], us])
    n = len(t_sw)
    xa = np.concatenate([pb.x0, pb.x0[lay.position_ned]])
    tk = np.linspace(0, pb.horizon, N + 1)[:-1]
    uo_flat = np.concatenate(list(u_open), axis=1)  # (nw, n*N)
    xs_b, us_b = roll.map(n, "thread", 2)(np.tile(xa[:, None], (1, n)), np.tile(tk[None, :], (1, n)), uo_flat,
                                          np.asarray(t_sw, float)[None, :])  # fmt: skip
    xs_b = np.array(xs_b).reshape(nx, n, N).transpose(1, 0, 2)
    us_b = np.array(us_b).reshape(pl.n_rotors, n, N).transpose(1, 0, 2)
    return np.concatenate([np.tile(pb.x0[None, :, None], (n, 1, 1)), xs_b], axis=2), us_b


def pulse_lqr_search(pb, samples=2000, seed=0, t_max=1.0, batch=500, jit=True, seg_max=0.3):
    """Random pulse sequences of at most ``t_max`` s, then the LQR; rows sorted best first, and the arrays."""
    from relaxhover.control import LqrController

    ctrl = LqrController(vehicle=pb.vehicle, failed=pb.failed, gyro_sign=pb.plant.gyro_sign)
    rng = np.random.default_rng(seed)
    nw = len(pb.working)
    draws = [draw_pulses(rng, pb.intervals, pb.h, nw, t_max, seg_max) for _ in range(samples)]
    rows, xs_keep, us_keep = [], {}, {}
    for b0 in range(0, samples, batch):
        chunk = draws[b0 : b0 + batch]
        x_all, u_all = pulse_lqr_rollout(pb, ctrl, [d[0] for d in chunk], [d[1] for d in chunk], jit=jit)
        ok, loss, spin = evaluate(pb, ctrl, x_all)
        for j, d in enumerate(chunk):
            i = b0 + j
            rows.append({"index": i, "reached": bool(ok[j]), "loss": float(loss[j]), "max_spin": float(spin[j]),
                         "t_switch": d[1], "params": d[2]})  # fmt: skip
            if ok[j]:
                xs_keep[i], us_keep[i] = x_all[j], u_all[j]
    rows.sort(key=lambda r: (not r["reached"], r["loss"] if r["reached"] else np.inf))
    return rows, xs_keep, us_keep


def beam_then_lqr(
    pb, n_levels=8, hold_k=3, width=400, pq_bound=30.0, test_every=0.25, seed=0, jit=True, score="yaw", pick="loss"
):
    """Beam search over held duties of the working rotor, each kept state tested by an LQR rollout.

    Every step holds one of ``n_levels`` duties for ``hold_k`` OCP intervals on the OCP's integrator (full
    plant). Children with ``|p|, |q| <= pq_bound`` are binned in cells ``(10, 10, 1, 100)`` of
    ``(p, q, r, w)`` (one per cell, the most negative yaw rate along the relaxed hover's); half the beam is
    the most negative r, half a seeded random draw. Every ``test_every`` s all kept states are handed to
    the LQR (holding the current position) for the rest of the horizon (``score="dist"``: rank by the
    distance of the body rates to the relaxed hover's instead of by the yaw rate); a state passes if that rollout
    is near the target over the last second. Returns a dict of counts and the best passing state.
    """
    from relaxhover.control import LqrController
    from relaxhover.jit import rk4_interval

    pl = pb.plant
    lay = pl.layout
    nx, N = pl.nx, pb.intervals
    ctrl = LqrController(vehicle=pb.vehicle, failed=pb.failed, gyro_sign=pb.plant.gyro_sign)
    x = ca.SX.sym("x", nx)
    uw = ca.SX.sym("u", len(pb.working))
    xh = x
    for _ in range(hold_k):
        xh = rk4_interval(pl.f, xh, pb.full_duty(uw), pb.h, pb.substeps)
    hold = ca.Function("beam_hold", [x, uw], [xh])
    mask = ca.DM(np.where(np.isin(range(pl.n_rotors), pb.working), np.inf, 0.0))
    u_l = ca.fmin(ctrl.law_with_reference(x, x[lay.position_ned]), mask)
    lqr_step = ca.Function("beam_lqr", [x], [rk4_interval(pl.f, x, u_l, pb.h, pb.substeps)])
    if jit:
        from relaxhover.jit import compile_function

        hold, _ = compile_function(hold)
        lqr_step, _ = compile_function(lqr_step)
    lv = np.linspace(0.0, 1.0, n_levels)
    r_sign = float(np.sign(pb.equilibrium.omega_body[2]))
    rng = np.random.default_rng(seed)
    iz = lay.position_ned.start + 2
    z0 = pb.x0[iz]
    xs = pb.x0[:, None]
    hist = np.zeros((0, 1))  # duty of every hold step so far, per kept state
    zmax = np.array([0.0])
    n_tail = max(1, int(np.ceil(1.0 / pb.h)))
    mapped, out = {}, {"tested": 0, "passed": 0, "best": None, "steps": 0, "best_r": []}
    k_every = max(1, int(round(test_every / (hold_k * pb.h))))
    step_i = 0
    while (step_i + 1) * hold_k < N - n_tail - 10:
        m = xs.shape[1] * lv.size
        if m not in mapped:
            mapped[m] = hold.map(m, "thread", 2)
        xn = np.array(mapped[m](np.repeat(xs, lv.size, axis=1), np.tile(lv, xs.shape[1])[None, :]))
        zm = np.maximum(np.repeat(zmax, lv.size), xn[iz] - z0)
        hn = np.vstack([np.repeat(hist, lv.size, axis=1), np.tile(lv, xs.shape[1])[None, :]])
        ok = np.all(np.isfinite(xn), axis=0) & (np.abs(xn[3]) <= pq_bound) & (np.abs(xn[4]) <= pq_bound)
        xn, zm, hn = xn[:, ok], zm[ok], hn[:, ok]
        step_i += 1
        if xn.shape[1] == 0:
            break
        w1 = xn[lay.rotor_speed.start + pb.working[0]]
        key = np.floor(np.vstack([xn[3] / 10, xn[4] / 10, xn[5] / 1.0, w1 / 100])).astype(np.int64)
        if score == "dist":
            sc = np.linalg.norm(xn[3:6] - np.asarray(pb.equilibrium.omega_body)[:, None], axis=0)
        else:
            sc = -r_sign * xn[5]
        order = np.lexsort((sc, *key[::-1]))
        kk = key[:, order]
        first = np.r_[True, np.any(kk[:, 1:] != kk[:, :-1], axis=0)]
        sel = order[first]
        sel = sel[np.argsort(sc[sel], kind="stable")]
        if sel.size > width:
            h2 = width // 2
            sel = np.r_[sel[:h2], np.sort(rng.choice(sel[h2:], width - h2, replace=False))]
        xs, zmax, hist = xn[:, sel], zm[sel], hn[:, sel]
        out["best_r"].append(float(xs[5, 0]))
        if step_i % k_every == 0:
            k0 = step_i * hold_k
            n_rest = N - k0
            roll = lqr_step.mapaccum(n_rest).map(xs.shape[1], "thread", 2)
            xr = np.array(roll(xs)).reshape(nx, xs.shape[1], n_rest).transpose(1, 2, 0)
            good = np.all(ctrl.near_target(xr[:, -n_tail:, :]), axis=1)
            loss = np.maximum(zmax, np.nanmax(xr[:, :, iz] - z0, axis=1))
            out["tested"] += int(xs.shape[1])
            out["passed"] += int(np.sum(good))
            if np.any(good):
                j = int(np.argmin(np.where(good, loss, np.inf)))
                if out["best"] is None or (pick == "loss" and loss[j] < out["best"]["loss"]):
                    out["best"] = {"t": k0 * pb.h, "k0": k0, "loss": float(loss[j]), "state_rates": xs[3:6, j].tolist(),
                                   "duty_holds": hist[:, j].tolist(), "hold_k": hold_k}  # fmt: skip
    out["steps"] = step_i
    return out


def beam_guess(nlp, best):
    """OCP first guess from a passing beam state: its held duties up to ``k0``, then the LQR (current position)."""
    from ocp.warmstart import closed_loop_rollout
    from relaxhover.control import LqrController

    pb = nlp.problem
    k0, hk = best["k0"], best["hold_k"]
    u = np.zeros((pb.plant.n_rotors, pb.intervals))
    for i, d in enumerate(best["duty_holds"]):
        u[pb.working[0], i * hk : (i + 1) * hk] = d
    x_ol = nlp.rollout(u)
    ctrl = LqrController(vehicle=pb.vehicle, failed=pb.failed, gyro_sign=pb.plant.gyro_sign)
    xc, uc = closed_loop_rollout(nlp, ctrl.law_with_reference, None, x0=x_ol[:, k0])
    x = np.hstack([x_ol[:, :k0], xc[:, : pb.intervals - k0 + 1]])
    uu = np.hstack([u[:, :k0], uc[:, : pb.intervals - k0]])
    n_tail = max(1, int(np.ceil(1.0 / pb.h)))
    return x, uu, bool(np.all(ctrl.near_target(x[:, -n_tail:].T))), nlp.max_altitude_loss(x)
