"""The numbers of the comparison report, recomputed from its result files.

:func:`compute_summary` reads every result of a report plan (equilibria, damping sweep, passive runs, delay
sweep, OCPs, LQR runs) and returns the content of ``summary.json``: the metrics of every table, computed by
:func:`altitude_loss_after` and :func:`settle_time` from the stored trajectories (NED, z down, SI units).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "GYRO_RANGE_DEG_S",
    "VERDICTS",
    "altitude_loss_after",
    "settle_time",
    "verdict",
    "delay_bracket",
    "delay_sweep",
    "compute_summary",
]

#: Gyro range of the report's metrics, deg/s (the range the paper names for its flight test).
GYRO_RANGE_DEG_S = 2000.0
#: Fields of a relaxed-hover row (:meth:`relaxhover.equilibrium.Equilibrium.to_dict`) kept in ``summary.json``.
_EQUILIBRIUM_FIELDS = (
    "failed",
    "exists",
    "feasible",
    "spin_rate",
    "tilt_deg",
    "duty",
    "omega_body",
    "residual",
    "reason",
)


def altitude_loss_after(t, z, t_fail) -> float:
    """``max_{t >= t_fail} z(t) - z(t_fail)``, m (NED z down); NaN-safe.

    Parameters
    ----------
    t : (N,) array_like
        Sample times, s, ascending.
    z : (N,) array_like
        NED down position, m.
    t_fail : float
        Failure time, s; the segment starts at the first sample at or after it.

    Returns
    -------
    float
        Altitude loss, m (>= 0); inf when the segment is empty or holds a non-finite value.
    """
    i0 = int(np.searchsorted(t, t_fail - 1e-9))
    seg = np.asarray(z[i0:], dtype=float)
    if seg.size == 0 or not np.all(np.isfinite(seg)):
        return math.inf
    return float(max(0.0, np.max(seg - seg[0])))


def settle_time(t, omega, vz, t_fail, spin_eq, rel_tol=0.1, vz_tol=0.5):
    """Return the settling time after ``t_fail``, s.

    The settling time is the first time after ``t_fail`` from which ``||Omega| - spin_eq| <= rel_tol spin_eq``
    (body rates in rad/s) and ``|vz| <= vz_tol`` (NED vertical velocity, m/s) hold until the end of the run;
    None if they do not hold at the end (or ``spin_eq`` is None or not finite).

    Parameters
    ----------
    t : (N,) ndarray
        Sample times, s, ascending.
    omega : (N, 3) ndarray
        Body rates ``Omega_b`` (FRD), rad/s.
    vz : (N,) ndarray
        NED vertical velocity (down positive), m/s.
    t_fail : float
        Time of the last failure, s.
    spin_eq : float or None
        Relaxed-hover spin rate ``|Omega|`` of the final failure set, rad/s.
    rel_tol : float
        Relative tolerance on the spin rate.
    vz_tol : float
        Tolerance on the vertical speed, m/s.

    Returns
    -------
    float or None
        Settling time after ``t_fail``, s.
    """
    if spin_eq is None or not np.isfinite(spin_eq):
        return None
    spin = np.linalg.norm(omega, axis=1)
    ok = (np.abs(spin - spin_eq) <= rel_tol * spin_eq) & (np.abs(vz) <= vz_tol) & np.isfinite(spin)
    after = t >= t_fail - 1e-9
    if not ok[-1] or not np.any(after):
        return None
    bad = np.flatnonzero(after & ~ok)
    start = t[bad[-1] + 1] if bad.size else t[np.argmax(after)]
    return float(start - t_fail)


def _peak_deg_s(omega) -> list:
    return np.degrees(np.max(np.abs(omega), axis=0)).tolist()


def delay_sweep(
    cfg, suffix: str, passive_metrics, ocp_metrics, lqr_metrics, g: str, certify_metrics
) -> tuple[dict, dict]:
    """Return the delay sweep of one gyro sign and failure mode and its OCP metrics per delay.

    Parameters
    ----------
    cfg : analysis.report.build.ReportConfig
        The delays (s), first failure time (s) and failure sets.
    suffix : str
        Task-name suffix of the failure mode (:func:`analysis.report.tasks.mode_suffix`).
    passive_metrics, ocp_metrics, lqr_metrics, certify_metrics : callable
        Metrics of a task by name (``passive_metrics(name, t_fail, failed)``).
    g : str
        Gyro sign.

    Returns
    -------
    sweep : dict
        Per delay (s): passive and LQR loss after the third failure (m) and lost, the optimal loss (m), the
        verdict on the best possible response (:func:`verdict`), the smallest survived delays and the bracket
        of the smallest delay the best response survives.
    ocps : dict
        OCP metrics by delay (``"0.25"``).
    """
    delays = cfg.resolved_delays()
    sweep = {
        "delay": list(delays),
        "passive_loss_after_third": [],
        "passive_lost": [],
        "optimal_loss": [],
        "lqr_loss_after_third": [],
        "lqr_lost": [],
        "verdicts": [],
    }
    ocps = {}
    for d in delays:
        pm = passive_metrics(f"delay_{d:.2f}_{g}{suffix}", cfg.first_failure_s + d, cfg.failed_triple)
        om = ocp_metrics(f"ocp_{d:.2f}_{g}{suffix}")
        ocps[f"{d:.2f}"] = om
        sweep["passive_loss_after_third"].append(pm["altitude_loss_after_last_failure"])
        sweep["passive_lost"].append(pm["lost"])
        sweep["optimal_loss"].append(om["max_altitude_loss"])
        lm = lqr_metrics(f"lqr_{d:.2f}_{g}{suffix}")
        sweep["lqr_loss_after_third"].append(lm["altitude_loss_after_last_failure"])
        sweep["lqr_lost"].append(lm["lost"])
        sweep["verdicts"].append(verdict(om, certify_metrics(f"certify_{d:.2f}_{g}{suffix}")))
    # sanity of optimality: the optimum from the passive state at the third failure loses no more altitude
    # than the passive controller does from there (checked where the passive controller recovers)
    sweep["optimum_not_worse_than_passive"] = [
        None if (lost or o is None) else bool(o <= p + 1e-6)
        for p, lost, o in zip(
            sweep["passive_loss_after_third"], sweep["passive_lost"], sweep["optimal_loss"], strict=True
        )
    ]
    survived = [d for d, lost in zip(delays, sweep["passive_lost"], strict=True) if not lost]
    sweep["smallest_survived_delay"] = min(survived) if survived else None
    always = None
    for d, lost in sorted(zip(delays, sweep["passive_lost"], strict=True), reverse=True):
        if lost:
            break
        always = d
    sweep["survives_all_delays_from"] = always
    # headline: smallest delay of the sweep at which each controller survives the third failure (the
    # optimum "survives" where a validated optimum exists: it reaches the relaxed hover within the horizon)
    ok_lqr = [d for d, lost in zip(delays, sweep["lqr_lost"], strict=True) if not lost]
    ok_opt = [d for d, o in zip(delays, sweep["optimal_loss"], strict=True) if o is not None]
    sweep["smallest_survived_delay_lqr"] = min(ok_lqr) if ok_lqr else None
    sweep["smallest_survived_delay_optimal"] = min(ok_opt) if ok_opt else None
    sweep["optimal_bracket"] = delay_bracket(delays, [v["verdict"] for v in sweep["verdicts"]])
    return sweep, ocps


#: The three answers about the best possible response from a state (docs/certificate.md).
VERDICTS = ("optimum", "certified", "none found")


def verdict(ocp_metrics: dict, certify_metrics: dict) -> dict:
    """Return the verdict on the best response from one state: an optimum, a certificate, or neither.

    Parameters
    ----------
    ocp_metrics : dict
        The OCP's metrics (``converged``, ``max_altitude_loss`` in m, ``uncertainty`` in m, ``loss_text``,
        ``initialization``: ``"stored"`` marks a bundled optimum that the solve re-converged and validated).
    certify_metrics : dict
        The certificate check (``certified``, ``reason``, ``verification``).

    Returns
    -------
    dict
        ``verdict`` (one of :data:`VERDICTS`), ``text`` (what the report prints), ``loss`` and ``uncertainty``
        (m, for an optimum), ``reason``.
    """
    if ocp_metrics.get("converged"):
        text = ocp_metrics.get("loss_text") or f"{ocp_metrics['max_altitude_loss']:.2f} m"
        if ocp_metrics.get("initialization") == "stored":  # a bundled optimum, re-converged and validated
            text += " (stored optimum)"
        return {
            "verdict": "optimum",
            "text": f"optimum {text}",
            "loss": ocp_metrics["max_altitude_loss"],
            "uncertainty": ocp_metrics.get("uncertainty"),
            "reason": None,
        }
    if certify_metrics.get("certified"):
        return {
            "verdict": "certified",
            "text": "no recovery exists (certified within the model, any duty signal, any horizon)",
            "loss": None,
            "uncertainty": None,
            "reason": certify_metrics.get("reason"),
        }
    why = "; ".join(r for r in (ocp_metrics.get("error"), certify_metrics.get("reason")) if r)
    return {
        "verdict": "none found",
        "text": "none found (not certified)",
        "loss": None,
        "uncertainty": None,
        "reason": why or None,
    }


def delay_bracket(delays, verdicts) -> dict:
    """Bracket the smallest third-failure delay the best response survives.

    Parameters
    ----------
    delays : sequence of float
        s, ascending or not.
    verdicts : sequence of str
        :data:`VERDICTS` per delay.

    Returns
    -------
    dict
        ``certified_lost_up_to``: the largest delay up to which every delay of the sweep is certified lost
        (None if the smallest is not); ``optimum_from``: the smallest delay from which every delay has an optimum
        (None if the largest has none). Between the two, nothing is known.
    """
    pairs = sorted(zip((float(d) for d in delays), verdicts, strict=True))
    lo = None
    for d, v in pairs:
        if v != "certified":
            break
        lo = d
    hi = None
    for d, v in reversed(pairs):
        if v != "optimum":
            break
        hi = d
    return {"certified_lost_up_to": lo, "optimum_from": hi}


def compute_summary(cfg, vehicle, plan) -> dict:
    """Every number of the report, recomputed from the result files of ``plan``.

    Parameters
    ----------
    cfg : analysis.report.build.ReportConfig
        The report options (gyro signs, failure sets, first failure time in s, damping in N m s/rad).
    vehicle : relaxhover.vehicle.Vehicle
        The vehicle; its relaxed hovers at ``cfg.damping`` give the settle-time targets.
    plan : plan of :func:`analysis.report.build.build_plan`
        Its ``tasks`` by name, each with the ``path`` of its result file.

    Returns
    -------
    dict
        The content of ``summary.json`` without the options, versions and timing.
    """
    import ocp
    from ocp.result import format_loss
    from relaxhover.equilibrium import solve_equilibrium
    from relaxhover.io import load_npz
    from relaxhover.metrics import summarize
    from relaxhover.simulate import SimulationResult

    tasks = plan.tasks
    from analysis.report.tasks import mode_suffix

    out = {
        "equilibria": {},
        "gamma_sweep": {},
        "passive": {},
        "delay_sweep": {},
        "ocp": {},
        "metrics_table": [],
        "delay_sweep_modes": {},
        "ocp_modes": {},
    }
    eq_cache = {}

    def spin_eq(failed, g):
        k = (tuple(failed), g)
        if k not in eq_cache:
            e = solve_equilibrium(vehicle, failed=failed, gyro_sign=g, damping=cfg.damping)
            eq_cache[k] = e.spin_rate if e.exists else None
        return eq_cache[k]

    third_t = {"double": cfg.first_failure_s, "fig7": cfg.first_failure_s + 1.0, "triple": cfg.first_failure_s}
    final_set = {"double": cfg.failed_double, "fig7": cfg.failed_triple, "triple": cfg.failed_triple}
    for g in cfg.gyro_signs:
        _, meta = load_npz(tasks[f"equilibria_{g}"].path)
        out["equilibria"][g] = [
            {k: r[k] for k in _EQUILIBRIUM_FIELDS}
            | {
                "spin_rate_deg_s": None if r["spin_rate"] is None else math.degrees(r["spin_rate"]),
                "above_gyro_range": bool(r["exists"] and math.degrees(r["spin_rate"]) > GYRO_RANGE_DEG_S),
            }
            for r in meta["rows"]
        ]
        out["gamma_sweep"][g] = {}
        for fs in (cfg.failed_double, cfg.failed_triple):
            arr, _ = load_npz(tasks[f"gamma_{''.join(map(str, fs))}_{g}"].path)
            out["gamma_sweep"][g][",".join(map(str, fs))] = {
                k: arr[k].tolist() for k in ("gamma", "spin_rate", "feasible")
            }

        def passive_metrics(name, tf, fset, g=g):
            res = SimulationResult.from_npz(tasks[name].path)
            s = summarize(res, gyro_range_deg_s=GYRO_RANGE_DEG_S)
            return {
                "max_altitude_loss": s["max_altitude_loss"],
                "altitude_loss_after_last_failure": altitude_loss_after(res.t, res.position_ned[:, 2], tf),
                "lost": bool(s["lost"]),
                "lost_reason": s["lost_reason"],
                "settle_time": settle_time(res.t, res.omega_body, res.velocity_ned[:, 2], tf, spin_eq(fset, g)),
                "peak_rates_deg_s": _peak_deg_s(res.omega_body),
                "first_gyro_saturation_time": s["first_gyro_saturation_time"],
                "steady_spin_rate": s["steady_spin_rate"],
                "relaxed_hover_spin_rate": spin_eq(fset, g),
            }

        def ocp_metrics(name, g=g):
            arr0, meta0 = load_npz(tasks[name].path)
            if meta0.get("converged") is False:
                return {
                    "converged": False,
                    "error": meta0.get("error"),
                    "max_altitude_loss": None,
                    "uncertainty": None,
                    "loss_text": None,
                    "peak_rates_deg_s": None,
                    "status": "not converged",
                    "iterations": None,
                    "wall_time_s": None,
                    "initialization": None,
                    "horizon": None,
                    "intervals": None,
                    "starts_agreeing": None,
                    "starts": None,
                }
            res = ocp.OcpResult.from_npz(tasks[name].path)
            arr = res.arrays()
            z = arr["position_ned"][:, 2]
            init = res.meta.get("initialization") or {}
            loss = float(max(0.0, np.max(z - z[0])))
            acc = res.meta.get("accuracy") or {}
            unc = acc.get("uncertainty_m")
            return {
                "converged": True,
                "max_altitude_loss": loss,
                "uncertainty": unc,
                "loss_text": format_loss(loss, unc) if unc else None,
                "accuracy": acc or None,
                "peak_rates_deg_s": _peak_deg_s(arr["omega_body"]),
                "horizon": float(arr["t"][-1] - arr["t"][0]),
                "intervals": res.meta.get("intervals"),
                "status": res.meta.get("status"),
                "iterations": res.meta.get("iterations_total", res.meta.get("iterations")),
                "wall_time_s": res.meta.get("wall_time_s"),
                "initialization": init.get("strategy") if isinstance(init, dict) else init,
                "starts_agreeing": res.meta.get("starts_agreeing"),
                "starts": res.meta.get("starts"),
                "starts_converged": res.meta.get("starts_converged"),
                "starts_spread": res.meta.get("starts_spread"),
            }

        def certify_metrics(name):
            arr0, meta0 = load_npz(tasks[name].path)
            return {k: meta0.get(k) for k in ("certified", "verdict", "reason", "degree", "verification", "timing")}

        def lqr_metrics(name, g=g):
            res = SimulationResult.from_npz(tasks[name].path)
            s = summarize(res, gyro_range_deg_s=GYRO_RANGE_DEG_S)
            return {
                "altitude_loss_after_last_failure": altitude_loss_after(res.t, res.position_ned[:, 2], 0.0),
                "lost": bool(s["lost"]),
                "lost_reason": s["lost_reason"],
            }

        out["passive"][g] = {sc: passive_metrics(f"sim_{sc}_{g}", third_t[sc], final_set[sc]) for sc in third_t}
        out["delay_sweep_modes"][g] = {}
        out["ocp_modes"][g] = {}
        for mode in cfg.resolved_failure_modes(g):
            sweep, ocps = delay_sweep(
                cfg, mode_suffix(mode), passive_metrics, ocp_metrics, lqr_metrics, g, certify_metrics
            )
            out["delay_sweep_modes"][g][mode] = sweep
            out["ocp_modes"][g][mode] = ocps
        out["delay_sweep"][g] = out["delay_sweep_modes"][g]["brake"]
        out["ocp"][g] = out["ocp_modes"][g]["brake"]
        dbl, trp = ",".join(map(str, cfg.failed_double)), ",".join(map(str, cfg.failed_triple))
        rest = ",".join(str(m) for m in cfg.failed_triple if m not in cfg.failed_double)
        rows = (
            ("double", f"double failure {dbl}", None),
            ("fig7", f"Fig. 7: {dbl}, then {rest} after 1 s", "1.00"),
            ("triple", f"simultaneous {trp}", "0.00"),
        )
        sweep = out["delay_sweep"][g]
        for sc, label, okey in rows:
            pm = out["passive"][g][sc]
            opt = out["ocp"][g].get(okey) if okey else None
            oloss = opt["max_altitude_loss"] if opt else None
            ploss = pm["altitude_loss_after_last_failure"]
            best = None
            if okey is not None and float(okey) in sweep["delay"]:
                best = sweep["verdicts"][sweep["delay"].index(float(okey))]
            ratio = (ploss / oloss) if (oloss is not None and oloss >= 1e-3 and math.isfinite(ploss)) else None
            out["metrics_table"].append(
                {
                    "scenario": sc,
                    "label": label,
                    "gyro_sign": g,
                    "passive_loss_after_last_failure": ploss,
                    "optimal_loss": oloss,
                    "optimal_uncertainty": opt.get("uncertainty") if opt else None,
                    "best_response": best,
                    "ratio": ratio,
                    "passive_lost": pm["lost"],
                    "passive_settle_time": pm["settle_time"],
                    "passive_peak_rates_deg_s": pm["peak_rates_deg_s"],
                    "optimal_peak_rates_deg_s": opt["peak_rates_deg_s"] if opt else None,
                    "passive_above_gyro_range": bool(max(pm["peak_rates_deg_s"]) > GYRO_RANGE_DEG_S),
                }
            )
    out["definitions"] = {
        "altitude_loss_after_last_failure": "max over t >= t_f of z(t) - z(t_f), m (NED z down)",
        "settle_time": "s after the last failure from which |Omega| stays within 10 % of the relaxed-hover spin rate "
        "and |v_z| < 0.5 m/s until the end of the run (passive runs only: the optimum's tail is shaped by the "
        "secondary terms of its objective, so its settling time is not a property of the optimum)",
        "optimal loss": "the validated IPOPT optimum from the state at the last failure, +- its uncertainty "
        "(re-simulation tolerance + measured bias of the secondary objective terms + spread of the starts, "
        "docs/ocp.md)",
        "certified": "no duty signal of the working rotor brings the rates within 20 % of the relaxed hover's, "
        "proven by a barrier certificate checked rigorously (docs/certificate.md)",
        "ratio": "passive / optimal altitude loss after the last failure (None if the optimum loses < 1 mm)",
        "gyro_range_deg_s": GYRO_RANGE_DEG_S,
    }
    return out
