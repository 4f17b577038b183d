"""``relaxhover simulate``: closed-loop run of the passive INDI/WLS controller with rotor failures.

A thin layer over :func:`relaxhover.simulate.simulate`; writes ``--out`` (npz + meta.json, atomic)
and ``--plot`` (PNG, Fig. 7 panels) only after a successful run.
"""

from __future__ import annotations

import math

from ..controllers import CONTROLLERS
from ..errors import InputError
from .common import add_jit, add_outputs, add_vehicle_args, parse_damping, print_json

__all__ = ["register", "run"]


def register(subparsers):
    """Add the ``simulate`` subcommand and its options to ``subparsers``.

    Notes
    -----
    The body is the command's option table, one ``add_argument`` per option in ``--help`` order, so it
    stays one function: split up, the table would not read as the command's interface.
    """
    p = subparsers.add_parser(
        "simulate",
        help="closed-loop simulation with rotor failures (passive INDI + WLS)",
        description="Simulate the passive INDI/WLS controller (Beyer et al. 2022) on the plant with rotor "
        "failures. Scenarios: hover, double (2,4 @ 1 s), fig7 (2,4 @ 1 s, 3 @ 2 s, Gamma 0.0019), "
        "triple-simultaneous (2,3,4 @ 1 s), square (2,4 @ 1 s, 5 m square by sticks, Gamma 2.898e-3).",
    )
    add_vehicle_args(p, scenarios=True)
    p.add_argument(
        "--scenario",
        default="hover",
        metavar="NAME",
        help="hover | double | fig7 | triple-simultaneous | square (default: hover)",
    )
    p.add_argument(
        "--fail",
        action="append",
        default=None,
        metavar="M@T[:SLEW][:MODE]",
        help="fail motor M (1-based) at T s, abruptly or with the failure factor falling at SLEW 1/s, in failure "
        "mode MODE (brake, coast or prop-loss; default --failure-mode); repeatable; replaces the scenario's "
        "failures",
    )
    p.add_argument(
        "--failure-mode",
        default="brake",
        choices=["brake", "coast", "prop-loss"],
        help="what a failed rotor does, for the scenario's failures and every --fail that names no mode: brake "
        "(duty cut, back-EMF brakes it; default), coast (no motor torque, it slows on its drag) or prop-loss "
        "(the propeller comes off: no thrust or drag, the bell keeps spinning on the commanded duty)",
    )
    p.add_argument("--duration", default=None, metavar="S", help="run length in s (default: the scenario's)")
    p.add_argument(
        "--plant-rate",
        default="1200",
        metavar="HZ",
        help="Heun integration rate, an integer multiple of 400 Hz (default 1200; 800 = authors' code)",
    )
    p.add_argument(
        "--gyro-range",
        default="none",
        metavar="DEG_S|none",
        help="range of the gyro the controller reads, deg/s: its readings clip there (e.g. 2000); default none: "
        "an ideal gyro, as all sensors are ideal unless an effect is asked for (saturation is then only reported "
        "against 2000 deg/s)",
    )
    p.add_argument(
        "--sensor-noise",
        default=None,
        metavar="gyro=STD,accel=STD",
        help="white sensor noise, standard deviation per 400 Hz controller sample: gyro in rad/s, "
        "accelerometer in m/s^2 (e.g. gyro=0.01,accel=0.05; default none)",
    )
    p.add_argument("--gyro-bias", default=None, metavar="P,Q,R", help="constant gyro bias, rad/s (FRD)")
    p.add_argument(
        "--gyro-delay", default=None, metavar="S", help="gyro transport delay, s, a multiple of the plant step"
    )
    p.add_argument(
        "--accel-range",
        default="none",
        metavar="G|none",
        help="accelerometer range in units of 9.80665 m/s^2 (default none = no clipping)",
    )
    p.add_argument(
        "--attitude",
        default="ideal",
        choices=["ideal", "complementary"],
        help="attitude the controller reads: ideal = the true attitude (default); complementary = the estimate "
        "of a complementary filter integrating the gyro readings, corrected by the accelerometer",
    )
    p.add_argument(
        "--attitude-gain",
        default=None,
        metavar="RAD_S",
        help="accelerometer correction gain of the complementary filter, rad/s (default 1; 0 = gyro only)",
    )
    p.add_argument("--seed", default="0", metavar="INT", help="seed of the sensor noise (default 0)")
    p.add_argument(
        "--controller",
        default="passive",
        choices=list(CONTROLLERS),
        help="passive: INDI/WLS of Beyer et al., which does not know the failures (default); lqr: the "
        "failure-aware relaxed-hover LQR (Mueller & D'Andrea), one design per failure phase, switching at "
        "the failure times (it ignores the sticks and holds its start position)",
    )
    p.add_argument(
        "--record-every",
        default="1",
        metavar="N",
        help="keep every N-th controller sample in --out (summary metrics use all; default 1)",
    )
    add_jit(p)
    p.add_argument("--out", default=None, metavar="FILE.npz", help="write the time histories (+ .meta.json)")
    p.add_argument("--plot", default=None, metavar="FILE.png", help="draw the Fig. 7 panels")
    p.add_argument("--json", action="store_true", help="print the summary metrics and options as JSON")
    add_outputs(p, out="file", plot="file")
    p.set_defaults(func=run)
    return p


def _positive(text, option):
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise InputError(f"{option}: expected a number, got {text!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise InputError(f"{option}: must be a finite number > 0, got {text!r}")
    return v


def _nonneg_int(text, option) -> int:
    try:
        v = int(str(text))
    except ValueError:
        raise InputError(f"{option}: expected a non-negative integer, got {text!r}") from None
    if v < 0:
        raise InputError(f"{option}: expected a non-negative integer, got {text!r}")
    return v


def _sensors(args):
    """SensorConfig from the options, or None for an ideal sensor set (today's loop)."""
    from ..sensors import SensorConfig, parse_gyro_range, parse_sensor_noise

    gyro = parse_gyro_range(args.gyro_range)
    accel = None if str(args.accel_range).lower() in ("none", "off") else _positive(args.accel_range, "--accel-range")
    kw = parse_sensor_noise(args.sensor_noise)
    if args.gyro_bias is not None:
        parts = str(args.gyro_bias).split(",")
        try:
            kw["gyro_bias"] = tuple(float(v) for v in parts)
        except ValueError:
            raise InputError(f"--gyro-bias: expected P,Q,R in rad/s, got {args.gyro_bias!r}") from None
    if args.gyro_delay is not None:
        try:
            kw["gyro_delay_s"] = float(args.gyro_delay)
        except ValueError:
            raise InputError(f"--gyro-delay: expected seconds, got {args.gyro_delay!r}") from None
    kw["attitude"] = args.attitude
    if args.attitude_gain is not None:
        try:
            kw["attitude_gain"] = float(args.attitude_gain)
        except ValueError:
            raise InputError(f"--attitude-gain: expected rad/s, got {args.attitude_gain!r}") from None
    cfg = SensorConfig(gyro_range_deg_s=gyro, accel_range_g=accel, **kw)
    cfg.delay_substeps(_positive(args.plant_rate, "--plant-rate"))
    return None if cfg.is_ideal else cfg


def run(args) -> int:
    """Run ``relaxhover simulate`` with the parsed ``args``; return the exit code."""
    from ..failures import parse_failure, validate_failures
    from ..scenarios import get_scenario
    from ..vehicle import load_vehicle

    scenario = get_scenario(args.scenario)
    vehicle = load_vehicle(args.vehicle)
    damping = parse_damping(args.damping)
    failures = None
    if args.fail is not None:
        failures = validate_failures([parse_failure(f, args.failure_mode) for f in args.fail], vehicle.n_rotors)
    else:
        validate_failures(scenario.failures, vehicle.n_rotors)
    duration = None if args.duration is None else _positive(args.duration, "--duration")
    plant_rate = _positive(args.plant_rate, "--plant-rate")
    sensors = _sensors(args)
    seed = _nonneg_int(args.seed, "--seed")
    record_every = _nonneg_int(args.record_every, "--record-every")
    if record_every < 1:
        raise InputError(f"--record-every: must be >= 1, got {args.record_every!r}")
    for path, ext, opt in ((args.out, ".npz", "--out"), (args.plot, ".png", "--plot")):
        if path is not None and not str(path).endswith(ext):
            raise InputError(f"{opt}: file name must end in {ext}, got {path!r}")

    from ..simulate import simulate

    res = simulate(
        vehicle,
        scenario=scenario,
        failures=failures,
        duration=duration,
        damping=None if damping is None else (damping[0] if len(damping) == 1 else damping),
        gyro_sign=args.gyro_sign,
        plant_rate=plant_rate,
        jit=args.jit,
        sensors=sensors,
        seed=seed,
        controller=args.controller,
        record_every=record_every,
        failure_mode=args.failure_mode,
    )
    if args.out:
        res.to_npz(args.out)
    if args.plot:
        from ..plotting import save_fig7

        save_fig7(res, args.plot)
    summary, opts = res.summary, res.meta["options"]
    if args.json:
        print_json({"options": opts, "vehicle": vehicle.name, "summary": summary, "timing": res.meta["timing"]})
        return 0
    print(_human(res, vehicle.name))
    for path in (args.out, args.plot):
        if path:
            print(f"  wrote {path}")
    return 0


def _fmt(v, unit, spec=".3f"):
    return "n/a" if v is None else f"{v:{spec}} {unit}"


def _human(res, vname) -> str:
    s, o = res.summary, res.meta["options"]
    fails = ", ".join(o["failures"]) or "none"
    used = res.meta.get("damping") if o["damping"] is None else o["damping"]
    damp = "of the vehicle file" if used is None else ", ".join(f"{g:g}" for g in used) + " N m s/rad"
    if o["damping"] is None and used is not None:
        damp += " (the vehicle file's)"
    rates = s["max_abs_rates"]
    sat = s["first_gyro_saturation_time"]
    status = f"LOST ({s['lost_reason']})" if s["lost"] else "recovered"
    lines = [
        f"relaxhover simulate: {vname}, scenario {o['scenario']}, {o['duration']:g} s, gyro sign {o['gyro_sign']}, "
        f"Gamma {damp}, plant {o['plant_rate']:g} Hz",
        f"  failures (motor@time[:slew][:mode]; mode brake unless named): {fails}",
        f"  outcome: {status}",
        f"  max altitude loss {_fmt(s['max_altitude_loss'], 'm')}, final altitude offset "
        f"{_fmt(s['final_altitude_offset'], 'm')}, max horizontal deviation {_fmt(s['max_horizontal_deviation'], 'm')}",
        "  max |p|, |q|, |r|: "
        + ("n/a" if rates[0] is None else ", ".join(f"{v:.1f}" for v in rates) + " rad/s")
        + f"; steady spin rate {_fmt(s['steady_spin_rate'], 'rad/s', '.2f')}",
        f"  sensors: {_sensor_text(o.get('sensors'))}",
        f"  gyro range {s['gyro_range_deg_s']:g} deg/s: "
        + (
            "not exceeded"
            if sat is None
            else f"exceeded first at t = {sat:.3f} s, {s['gyro_saturated_time']:.2f} s in total"
        ),
    ]
    if s["wls_not_converged_steps"]:
        lines.append(f"  warning: WLS allocation not converged in {s['wls_not_converged_steps']} steps")
    t = res.meta["timing"]
    lines.append(
        f"  run time {t['run_s']:.2f} s ({res.t[-1] / max(t['run_s'], 1e-9):.0f}x real time), "
        f"build {t['build_s']:.2f} s" + (", jit" if t["jit"] else "")
    )
    return "\n".join(lines)


def _sensor_text(cfg) -> str:
    if not cfg:
        return "ideal (the controller reads the true state)"
    parts = []
    g = cfg["gyro_range_deg_s"]
    parts.append("gyro unclipped" if g is None else f"gyro clips at {g:g} deg/s")
    if cfg["gyro_noise"]:
        parts.append(f"gyro noise {cfg['gyro_noise']:g} rad/s")
    if any(cfg["gyro_bias"]):
        parts.append("gyro bias " + ",".join(f"{b:g}" for b in cfg["gyro_bias"]) + " rad/s")
    if cfg["gyro_delay_s"]:
        parts.append(f"gyro delay {cfg['gyro_delay_s'] * 1e3:g} ms")
    if cfg["accel_range_g"] is not None:
        parts.append(f"accel clips at {cfg['accel_range_g']:g} g")
    if cfg["accel_noise"]:
        parts.append(f"accel noise {cfg['accel_noise']:g} m/s^2")
    if cfg.get("attitude") == "complementary":
        parts.append(f"attitude from a complementary filter (gain {cfg['attitude_gain']:g} rad/s)")
    return ", ".join(parts)
