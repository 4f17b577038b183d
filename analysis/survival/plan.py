"""Survivability sweeps: a grid over scenario, vehicle and sensor settings times a seeded Monte Carlo.

Base scenario
-------------
The successive triple failure of the paper's Fig. 7 (:data:`relaxhover.scenarios.SCENARIOS` ``"fig7"``):
motors 2 and 4 fail abruptly at ``t1 = 1 s`` (the *double failure*), motor 3 fails abruptly at
``t1 + delay``. The healthy vehicle starts in its static hover trim at the NED origin, sticks zero.

Dimensions (:data:`DIMENSIONS`; each has a base value and may be varied on a grid)
---------------------------------------------------------------------------------
``delay``
    s, delay of the third failure after the double failure (base 1 s, Fig. 7).
``damping``, ``damping_x``, ``damping_y``, ``damping_z``
    Rotational damping Gamma, N m s/rad, all axes or one FRD body axis (base 0.0019, Fig. 7; the moment
    is ``-diag(Gamma) Omega_b``, paper Eq. 9).
``gyro_sign``
    ``physical`` (rigid-body law, default) or ``paper`` (the sign behind the published figures).
``failure_mode``
    What every failed rotor does (docs/model.md §M11): ``brake`` (duty cut, back-EMF braking; default),
    ``coast`` (no motor torque) or ``prop-loss`` (the propeller comes off).
``controller``
    A name of :data:`analysis.survival.controllers.CONTROLLERS` (``passive``: the INDI + WLS controller of
    the paper; ``lqr``: the failure-aware relaxed-hover LQR, one design per failure phase).
``gyro_range``, ``gyro_noise``, ``gyro_bias``, ``gyro_delay``, ``accel_range``, ``accel_noise``
    Sensors between plant and controller (:class:`relaxhover.sensors.SensorConfig`): gyro range deg/s
    (base none: no clipping; e.g. 2000: the controller sees clipped rates), gyro white noise rad/s per
    controller sample, gyro bias rad/s (all axes), gyro transport delay s (a multiple of the plant step),
    accelerometer range in g (base none) and noise m/s^2 per sample. Base: ideal sensors (the true state).
``attitude``, ``attitude_gain``
    The attitude the controller reads: ``ideal`` (the true attitude, base) or ``complementary`` (the
    complementary filter of :mod:`relaxhover.sensors` on the measured rates and specific force), and that
    filter's gain in rad/s (base 1).

Monte Carlo
-----------
``samples`` runs per grid cell. Sample ``j`` scales the *true plant* by relative factors ``1 + s z`` with
``z`` a standard normal truncated to ``|z| <= 3`` (redrawn beyond) and ``s`` the relative standard deviation
of :data:`UNCERTAIN_PARAMETERS`; the controller keeps the nominal model. The draws of parameter ``p`` of
sample ``j`` come from ``numpy.random.SeedSequence(seed, spawn_key=(j, index of p))`` and the sensor-noise
seed of sample ``j`` from ``spawn_key=(j, 1000)``: sample ``j`` is the same perturbed vehicle with the same
noise in every grid cell (common random numbers), and adding a parameter leaves the others' draws alone.

Run ``i`` is sample ``i % samples`` of grid cell ``i // samples``; cells are the Cartesian product of the
varied dimensions in the order given, the last one fastest. Results are assembled by run index, so the
outcome does not depend on how the runs are split into chunks or where they execute.
"""

from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass, field

import numpy as np

from analysis.survival.controllers import CONTROLLERS
from relaxhover.errors import InputError
from relaxhover.failures import FAILURE_MODES
from relaxhover.metrics import LossCriteria
from relaxhover.scenarios import SCENARIOS

__all__ = [
    "Dimension",
    "DIMENSIONS",
    "sensor_config",
    "UNCERTAIN_PARAMETERS",
    "SENSOR_DIMENSIONS",
    "RunPoint",
    "SweepPlan",
    "make_plan",
    "parse_vary",
    "parse_uncertainty",
    "sample_factors",
    "sample_seed",
    "base_failure_times",
]

_FIG7 = SCENARIOS["fig7"]


def base_failure_times() -> tuple[float, float, tuple[int, ...], int]:
    """``(t1, delay, double_motors, third_motor)`` of the Fig. 7 scenario (s, s, 1-based motors)."""
    fails = sorted(_FIG7.failures, key=lambda f: (f.time, f.motor))
    t1 = fails[0].time
    double = tuple(f.motor for f in fails if f.time == t1)
    third = fails[-1]
    return float(t1), float(third.time - t1), double, int(third.motor)


@dataclass(frozen=True)
class Dimension:
    """A sweepable setting.

    Attributes
    ----------
    name : str
    unit : str
    doc : str
    choices : tuple of str or None
        Allowed values of a categorical dimension (None: a number).
    minimum : float
        Smallest allowed number (inclusive).
    none_ok : bool
        ``none`` is allowed (stored as +inf, e.g. a gyro range that never clips).
    sensor : bool
        A sensor setting.
    """

    name: str
    unit: str
    doc: str
    choices: tuple | None = None
    minimum: float = 0.0
    none_ok: bool = False
    sensor: bool = False


DIMENSIONS: dict[str, Dimension] = {
    d.name: d
    for d in (
        Dimension("delay", "s", "delay of the third failure after the double failure"),
        Dimension("damping", "N m s/rad", "rotational damping Gamma, all axes"),
        Dimension("damping_x", "N m s/rad", "rotational damping Gamma about the FRD x axis"),
        Dimension("damping_y", "N m s/rad", "rotational damping Gamma about the FRD y axis"),
        Dimension("damping_z", "N m s/rad", "rotational damping Gamma about the FRD z axis"),
        Dimension("gyro_sign", "", "sign of the rotor gyroscopic moment", choices=("physical", "paper")),
        Dimension("failure_mode", "", "what a failed rotor does", choices=FAILURE_MODES),
        Dimension("controller", "", "controller", choices=tuple(CONTROLLERS)),
        Dimension("gyro_range", "deg/s", "gyro measurement range (none: no clipping)", none_ok=True, sensor=True),
        Dimension("gyro_noise", "rad/s", "gyro white-noise standard deviation per sample", sensor=True),
        Dimension("gyro_bias", "rad/s", "gyro bias (all axes)", minimum=-math.inf, sensor=True),
        Dimension("gyro_delay", "s", "gyro transport delay", sensor=True),
        Dimension(
            "accel_range", "g", "accelerometer range, 9.80665 m/s^2 (none: no clipping)", none_ok=True, sensor=True
        ),
        Dimension("accel_noise", "m/s^2", "accelerometer white-noise standard deviation per sample", sensor=True),
        Dimension("attitude", "", "attitude the controller reads", choices=("ideal", "complementary"), sensor=True),
        Dimension("attitude_gain", "rad/s", "gain of the complementary attitude filter", sensor=True),
    )
}
SENSOR_DIMENSIONS = tuple(n for n, d in DIMENSIONS.items() if d.sensor)

#: Plant parameters with a relative uncertainty (key -> what it scales).
UNCERTAIN_PARAMETERS = {
    "mass": "vehicle mass m (one factor)",
    "inertia": "inertia tensor I -> S I S, S = diag(sqrt(f_x), sqrt(f_y), sqrt(f_z)) (one factor per axis)",
    "k": "thrust coefficient k (one factor for all rotors)",
    "d": "drag coefficient d (one factor for all rotors)",
    "rotor_inertia": "rotor inertia J (one factor for all rotors)",
    "torque_constant": "motor torque constant K_T (one factor)",
    "resistance": "motor resistance R (one factor)",
    "battery_voltage": "battery voltage V_bat (one factor)",
}
_NOISE_KEY = 1000
_Z_MAX = 3.0


def _base_values() -> dict:
    _, delay, _, _ = base_failure_times()
    return {
        "delay": delay,
        "damping": None,
        "damping_x": float(_FIG7.damping),
        "damping_y": float(_FIG7.damping),
        "damping_z": float(_FIG7.damping),
        "gyro_sign": "physical",
        "failure_mode": "brake",
        "controller": "passive",
        "gyro_range": math.inf,
        "gyro_noise": 0.0,
        "gyro_bias": 0.0,
        "gyro_delay": 0.0,
        "accel_range": math.inf,
        "accel_noise": 0.0,
        "attitude": "ideal",
        "attitude_gain": 1.0,
    }


def _number(text, what: str) -> float:
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise InputError(f"{what}: {text!r} is not a number") from None
    if not math.isfinite(v):
        raise InputError(f"{what}: {text!r} must be finite")
    return v


def check_value(name: str, value):
    """Validate one value of dimension ``name``; returns it normalised (float, +inf for none, or str).

    Parameters
    ----------
    name : str
        A key of :data:`DIMENSIONS`.
    value : str, float or None
        One of the dimension's choices, a number in its unit (:attr:`Dimension.unit`), or for a dimension
        with ``none_ok`` ``None``, ``"none"`` or ``"inf"``.

    Returns
    -------
    str or float
        The choice (stripped), the number, or +inf for none.

    Raises
    ------
    InputError
        If ``name`` is unknown or ``value`` is not allowed.
    """
    if name not in DIMENSIONS:
        raise InputError(f"unknown sweep parameter {name!r} (choose from {', '.join(DIMENSIONS)})")
    dim = DIMENSIONS[name]
    if dim.choices is not None:
        v = str(value).strip()
        if v not in dim.choices:
            raise InputError(f"{name}: unknown value {v!r} (choose from {', '.join(dim.choices)})")
        return v
    if dim.none_ok and (value is None or str(value).strip().lower() in ("none", "inf")):
        return math.inf
    v = _number(value, name)
    if v < dim.minimum or (dim.none_ok and v <= 0):
        raise InputError(f"{name}: {v:g} is out of range (must be {'>' if dim.none_ok else '>='} {dim.minimum:g})")
    return v


def parse_vary(text: str) -> tuple[str, tuple]:
    """Parse ``NAME=A:B:N`` (N evenly spaced values from A to B) or ``NAME=V1,V2,...``.

    Returns ``(name, values)``; unknown names, empty ranges and duplicate values raise InputError.
    """
    m = re.match(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*=\s*(.*?)\s*$", str(text))
    if not m:
        raise InputError(f"--vary: expected NAME=A:B:N or NAME=V1,V2,..., got {text!r}")
    name, spec = m.group(1), m.group(2)
    if name not in DIMENSIONS:
        raise InputError(f"--vary: unknown parameter {name!r} (choose from {', '.join(DIMENSIONS)})")
    if not spec:
        raise InputError(f"--vary {name}: empty range")
    if ":" in spec:
        parts = spec.split(":")
        if len(parts) != 3 or DIMENSIONS[name].choices is not None:
            raise InputError(f"--vary {name}: expected A:B:N (N points from A to B), got {spec!r}")
        a, b = _number(parts[0], f"--vary {name}"), _number(parts[1], f"--vary {name}")
        try:
            n = int(parts[2])
        except ValueError:
            raise InputError(f"--vary {name}: the number of points N must be an integer, got {parts[2]!r}") from None
        if n < 1:
            raise InputError(f"--vary {name}: empty range (N = {n} points)")
        if n > 1 and a == b:
            raise InputError(f"--vary {name}: {n} points between equal bounds {a:g}")
        values = tuple(float(v) for v in np.linspace(a, b, n))
    else:
        toks = [t.strip() for t in spec.split(",")]
        if any(not t for t in toks):
            raise InputError(f"--vary {name}: empty value in {spec!r}")
        values = tuple(toks)
    values = tuple(check_value(name, v) for v in values)
    if len(set(values)) != len(values):
        raise InputError(f"--vary {name}: repeated values in {spec!r}")
    return name, values


def parse_uncertainty(text) -> dict[str, float]:
    """Parse ``"mass=5%,inertia=10%"`` (or fractions, ``mass=0.05``) into relative standard deviations."""
    out: dict[str, float] = {}
    if text is None or not str(text).strip():
        return out
    for tok in str(text).split(","):
        key, sep, val = tok.partition("=")
        key, val = key.strip(), val.strip()
        if not sep or not key or not val:
            raise InputError(f"--uncertainty: expected NAME=REL[%], got {tok.strip()!r}")
        if key not in UNCERTAIN_PARAMETERS:
            raise InputError(
                f"--uncertainty: unknown parameter {key!r} (choose from {', '.join(UNCERTAIN_PARAMETERS)})"
            )
        rel = (
            _number(val[:-1], f"--uncertainty {key}") / 100.0
            if val.endswith("%")
            else _number(val, f"--uncertainty {key}")
        )
        if rel < 0:
            raise InputError(f"--uncertainty {key}: a relative standard deviation cannot be negative ({val})")
        if rel * _Z_MAX >= 1.0:
            raise InputError(f"--uncertainty {key}: {val} is too large (must be below {100 / _Z_MAX:.1f} %)")
        if key in out:
            raise InputError(f"--uncertainty: {key} given twice")
        out[key] = rel
    return out


def _truncated_normal(rng: np.random.Generator, n: int) -> np.ndarray:
    z = rng.standard_normal(n)
    while np.any(np.abs(z) > _Z_MAX):
        bad = np.abs(z) > _Z_MAX
        z[bad] = rng.standard_normal(int(bad.sum()))
    return z


def _factor_size(key: str, n_rotors: int) -> int:
    return 3 if key == "inertia" else 1


def sample_factors(seed: int, sample: int, uncertainty: dict, n_rotors: int) -> dict[str, np.ndarray]:
    """Relative factors ``1 + s z`` of Monte-Carlo sample ``sample`` for every key of ``uncertainty``.

    Parameters
    ----------
    seed : int
        Master seed of the sweep.
    sample : int
        Monte-Carlo sample index ``j`` (>= 0).
    uncertainty : dict
        Relative standard deviation ``s`` per key of :data:`UNCERTAIN_PARAMETERS` (missing keys: 0).
    n_rotors : int
        Rotor count of the vehicle (the factor sizes do not depend on it: a rotor parameter has one factor
        for all rotors).

    Returns
    -------
    dict of str -> ndarray
        One entry per key of :data:`UNCERTAIN_PARAMETERS` (3 factors for ``inertia``, one otherwise); ones for
        a key without uncertainty.
    """
    keys = list(UNCERTAIN_PARAMETERS)
    out = {}
    for key in keys:
        rel = uncertainty.get(key, 0.0)
        n = _factor_size(key, n_rotors)
        if rel == 0.0:
            out[key] = np.ones(n)
            continue
        rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(int(sample), keys.index(key))))
        out[key] = 1.0 + rel * _truncated_normal(rng, n)
    return out


def sample_seed(seed: int, sample: int) -> int:
    """Sensor-noise seed (0 .. 2**63 - 1) of Monte-Carlo sample ``sample``.

    Parameters
    ----------
    seed : int
        Master seed of the sweep.
    sample : int
        Monte-Carlo sample index ``j`` (>= 0).

    Returns
    -------
    int
        The seed of ``SeedSequence(seed, spawn_key=(sample, 1000))``, the same in every grid cell.
    """
    ss = np.random.SeedSequence(int(seed), spawn_key=(int(sample), _NOISE_KEY))
    return int(ss.generate_state(1, dtype=np.uint64)[0]) >> 1


@dataclass(frozen=True)
class RunPoint:
    """One run of a sweep: its index, grid cell, Monte-Carlo sample, settings, plant factors and seed."""

    index: int
    cell: int
    sample: int
    params: dict
    factors: dict
    seed: int


@dataclass(frozen=True, eq=False)
class SweepPlan:
    """A validated sweep: base values, grid, Monte Carlo and run options.

    Attributes
    ----------
    vehicle : Vehicle
        Nominal vehicle (the controller's model).
    base : dict
        Value of every dimension when it is not varied (``damping_x/y/z`` in N m s/rad).
    vary : tuple of (name, values)
        Grid dimensions in order (the last varies fastest).
    samples : int
    uncertainty : dict
        Relative standard deviations of :data:`UNCERTAIN_PARAMETERS`.
    seed : int
        Master seed.
    duration : float
        Run length, s.
    first_failure_s : float
        Time of the double failure, s.
    plant_rate : float
        Hz.
    jit : bool
    chunk_size : int
        Runs per task.
    criteria : LossCriteria
    """

    vehicle: object
    base: dict
    vary: tuple
    samples: int = 1
    uncertainty: dict = field(default_factory=dict)
    seed: int = 0
    duration: float = 10.0
    first_failure_s: float = 1.0
    plant_rate: float = 1200.0
    jit: bool = False
    chunk_size: int = 8
    criteria: LossCriteria = field(default_factory=LossCriteria)

    @property
    def shape(self) -> tuple[int, ...]:
        """Grid shape (one entry per varied dimension; ``()`` for a single cell)."""
        return tuple(len(v) for _, v in self.vary)

    @property
    def n_cells(self) -> int:
        """Number of grid cells."""
        return int(np.prod(self.shape, dtype=int))

    @property
    def n_runs(self) -> int:
        """Number of runs (cells times samples)."""
        return self.n_cells * self.samples

    def cell_values(self, cell: int) -> dict:
        """Return the varied settings of grid cell ``cell`` (name -> value)."""
        idx = np.unravel_index(int(cell), self.shape) if self.vary else ()
        return {name: values[i] for (name, values), i in zip(self.vary, idx, strict=True)}

    def run_params(self, cell: int) -> dict:
        """All settings of grid cell ``cell`` (``damping`` expanded to ``damping_x/y/z``)."""
        p = dict(self.base)
        cv = self.cell_values(cell)
        if "damping" in cv:
            for ax in "xyz":
                p[f"damping_{ax}"] = cv["damping"]
        p.update({k: v for k, v in cv.items() if k != "damping"})
        p.pop("damping", None)
        return p

    def points(self, indices=None) -> list[RunPoint]:
        """Run points (all, or those of ``indices``), each with its settings, plant factors and seed."""
        idx = range(self.n_runs) if indices is None else indices
        out = []
        for i in idx:
            cell, sample = divmod(int(i), self.samples)
            out.append(
                RunPoint(
                    int(i),
                    cell,
                    sample,
                    self.run_params(cell),
                    sample_factors(self.seed, sample, self.uncertainty, self.vehicle.n_rotors),
                    sample_seed(self.seed, sample),
                )
            )
        return out

    def chunks(self) -> list[list[int]]:
        """Run indices split into consecutive chunks of ``chunk_size`` (the tasks of an executor)."""
        n, k = self.n_runs, self.chunk_size
        return [list(range(a, min(a + k, n))) for a in range(0, n, k)]

    def to_dict(self) -> dict:
        """Plain-JSON description (for meta.json)."""
        return {
            "vehicle": self.vehicle.to_dict(),
            "base": {k: _plain(v) for k, v in self.base.items()},
            "vary": [[name, [_plain(v) for v in values]] for name, values in self.vary],
            "samples": self.samples,
            "uncertainty": dict(self.uncertainty),
            "seed": self.seed,
            "duration": self.duration,
            "first_failure_s": self.first_failure_s,
            "plant_rate": self.plant_rate,
            "jit": self.jit,
            "chunk_size": self.chunk_size,
            "criteria": self.criteria.__dict__,
            "scenario": "motors "
            + ",".join(map(str, base_failure_times()[2]))
            + f" fail at {self.first_failure_s:g} s, motor {base_failure_times()[3]} after the delay",
        }


def _plain(v):
    """Return ``v`` for JSON: an infinite range (no clipping) becomes ``"none"``."""
    return "none" if isinstance(v, float) and math.isinf(v) else v


def make_plan(
    vehicle="minnie",
    vary=(),
    samples: int = 1,
    uncertainty=None,
    seed: int = 0,
    base=None,
    duration: float = 10.0,
    plant_rate: float = 1200.0,
    jit: bool = False,
    chunk_size: int = 8,
    criteria: LossCriteria | None = None,
) -> SweepPlan:
    """Validate sweep options and return the :class:`SweepPlan` (InputError on any bad value).

    Parameters
    ----------
    vehicle : str, Path or Vehicle
        Nominal vehicle (bundled name, vehicle file or object); it must have the motors of the Fig. 7 scenario.
    vary : iterable of ``"NAME=SPEC"`` strings or ``(name, values)`` pairs
        Grid dimensions in order, the last varying fastest (:func:`parse_vary`; values in the units of
        :data:`DIMENSIONS`).
    samples : int
        Monte-Carlo samples per grid cell (>= 1).
    uncertainty : str or dict, optional
        ``"mass=5%,inertia=10%"`` or ``{"mass": 0.05}`` (relative standard deviations).
    seed : int
        Master seed (>= 0).
    base : dict, optional
        Base values of :data:`DIMENSIONS` (``damping`` sets all three axes).
    duration : float
        Run length, s; must leave at least 1 s after the last third failure.
    plant_rate : float
        Hz.
    jit : bool
        gcc-compile the closed loop of the runs (:mod:`relaxhover.jit`).
    chunk_size : int
        Runs per task (>= 1).
    criteria : LossCriteria, optional
        When a run counts as lost (default :class:`relaxhover.metrics.LossCriteria`).

    Returns
    -------
    SweepPlan
        The validated plan.
    """
    from relaxhover.vehicle import load_vehicle

    veh = load_vehicle(vehicle)
    t1, _, double, third = base_failure_times()
    if max(*double, third) > veh.n_rotors:
        raise InputError(f"the Fig. 7 scenario fails motors {double} and {third}; the vehicle has {veh.n_rotors}")
    b = _base_values()
    for k, v in (base or {}).items():
        if k == "damping" and v is not None:
            v = check_value("damping", v)
            b.update(damping_x=v, damping_y=v, damping_z=v)
        else:
            b[k] = check_value(k, v)
    b.pop("damping", None)
    grid, seen = [], set()
    for item in vary:
        name, values = (
            parse_vary(item) if isinstance(item, str) else (item[0], tuple(check_value(item[0], v) for v in item[1]))
        )
        if not values:
            raise InputError(f"--vary {name}: empty range")
        if name in seen:
            raise InputError(f"--vary {name} given twice")
        axes = {"damping_x", "damping_y", "damping_z"}
        if (name == "damping" and seen & axes) or (name in axes and "damping" in seen):
            raise InputError(f"--vary {name}: cannot vary damping and a per-axis damping together")
        seen.add(name)
        grid.append((name, tuple(values)))
    if isinstance(samples, bool) or not isinstance(samples, int | np.integer) or samples < 1:
        raise InputError(f"--samples must be an integer >= 1, got {samples!r}")
    unc = parse_uncertainty(uncertainty) if not isinstance(uncertainty, dict) else dict(uncertainty)
    for k, v in unc.items():
        parse_uncertainty(f"{k}={v!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise InputError(f"--seed must be an integer >= 0, got {seed!r}")
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int | np.integer) or chunk_size < 1:
        raise InputError(f"--chunk-size must be an integer >= 1, got {chunk_size!r}")
    dur = _number(duration, "--duration")
    delays = dict(grid).get("delay", (b["delay"],))
    if dur < t1 + max(delays) + 1.0:
        raise InputError(
            f"--duration {dur:g} s leaves less than 1 s after the last third failure (t = {t1 + max(delays):g} s)"
        )
    rate = _number(plant_rate, "--plant-rate")
    from relaxhover.control.params import ControllerParams
    from relaxhover.simulate import substeps_for

    substeps_for(rate, ControllerParams().ts)  # an integer multiple of the controller rate, else InputError
    _check_sensors(b, grid, rate)
    noisy = b["gyro_noise"] > 0 or b["accel_noise"] > 0 or any(n.endswith("_noise") for n, _ in grid)
    if samples > 1 and not unc and not noisy:
        raise InputError("--samples > 1 repeats the same run: give --uncertainty or sensor noise")
    return SweepPlan(
        vehicle=veh,
        base=b,
        vary=tuple(grid),
        samples=int(samples),
        uncertainty=unc,
        seed=int(seed),
        duration=dur,
        first_failure_s=t1,
        plant_rate=rate,
        jit=bool(jit),
        chunk_size=int(chunk_size),
        criteria=criteria or LossCriteria(),
    )


def _check_sensors(base: dict, grid: list, plant_rate: float):
    """Build the sensor configuration of every combination of sensor settings (InputError before any work)."""
    g = dict(grid)
    names = [n for n in SENSOR_DIMENSIONS if n in g]
    for combo in itertools.product(*[g[n] for n in names]):
        params = dict(base)
        params.update(zip(names, combo, strict=True))
        sensor_config(params).structure(plant_rate)


def sensor_config(params: dict):
    """:class:`relaxhover.sensors.SensorConfig` of a run's settings (``inf`` range = no clipping)."""
    from relaxhover.sensors import SensorConfig

    def rng(v):
        return None if not np.isfinite(v) else float(v)

    return SensorConfig(
        gyro_range_deg_s=rng(params["gyro_range"]),
        gyro_noise=float(params["gyro_noise"]),
        gyro_bias=(float(params["gyro_bias"]),) * 3,
        gyro_delay_s=float(params["gyro_delay"]),
        accel_range_g=rng(params["accel_range"]),
        accel_noise=float(params["accel_noise"]),
        attitude=str(params.get("attitude", "ideal")),
        attitude_gain=float(params.get("attitude_gain", 1.0)),
    )
