"""Rotor failure injection (docs/model.md §M11).

A failure does not zero a rotor's thrust: it scales the motor *duty cycle* (the motor voltage) by the
square of a failure factor, and the rotor spins down through its own motor dynamics (paper Eq. 7)::

    u_plant,i(t) = u_cmd,i(t) * f_i(t)**2

``f_i`` is the output of a rate limiter (initial output 1, falling slew ``S_i`` per second) driven by a
step from 1 to 0 at the failure time ``T_i``. Its closed form is

    f_i(t) = clip(1 - S_i (t - T_i), 0, 1)          (= 1 for t < T_i)

An *abrupt* failure (``slew=None``) uses an effectively infinite slew: ``f_i`` drops from 1 to 0 at the
first plant sample ``t_j >= T_i``, i.e. within one plant step. A slew of 0.2 /s ramps ``f_i`` from 1 to 0
in 5 s (the paper's "slow" run). The simulator samples ``f_i`` at the start of every plant step and holds
it over that step (the plant input is piecewise constant on the plant grid).

What a failed rotor does is its **failure mode** (docs/model.md §M11):

* ``brake`` (default): the duty is cut and the motor terminals stay connected, so back-EMF brakes the
  rotor (paper Eq. 7 with ``u = 0``); the braking torque reacts on the body.
* ``coast``: the ESC lets go: no motor torque at all, the rotor slows on its drag and the bearing friction
  only, and nothing but that friction reacts on the body.
* ``prop-loss``: the propeller comes off at the failure instant: thrust, drag torque and the propeller's
  share of the rotor inertia vanish (the bell keeps ``rotors.bell_inertia``), the motor keeps receiving the
  commanded duty. Always abrupt.

In the plant a failed rotor gets three per-rotor factors of the failure factor ``f``: the duty factor
(``f^2`` for brake and coast, 1 for prop-loss), the motor-torque factor (``f^2`` for coast, else 1) and the
attached-propeller fraction (``f^2`` for prop-loss, else 1; :func:`failure_effects`).

Times are in seconds, slews in 1/s; motor numbers are 1-based.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .errors import InputError

__all__ = [
    "FAILURE_MODES",
    "DEFAULT_FAILURE_MODE",
    "parse_failure_mode",
    "failure_modes",
    "failure_effects",
    "ABRUPT_SLEW",
    "TIME_EPS",
    "MotorFailure",
    "parse_failure",
    "validate_failures",
    "failure_arrays",
    "failure_factor_expr",
    "failure_factor_np",
]

#: Slew (1/s) used for an abrupt failure: ramps 1 -> 0 in 1e-30 s, far below any plant step.
ABRUPT_SLEW = 1.0e30
#: A failure at time T acts on plant samples t_j >= T - TIME_EPS (guards against rounding of k*Ts + j*h).
TIME_EPS = 1.0e-9
#: "Never fails" is encoded as a failure time far beyond any run with slew 0 (f stays 1).
_NEVER_TIME = 1.0e9

_FAIL_RE = re.compile(r"^\s*([^@:\s]+)\s*@\s*([^@:\s]+)\s*((?::\s*[^@:\s]+\s*){0,2})$")

#: What a failed rotor does (module docstring); ``brake`` is the model of the paper's simulation.
FAILURE_MODES = ("brake", "coast", "prop-loss")
DEFAULT_FAILURE_MODE = "brake"


def parse_failure_mode(mode) -> str:
    """Validate a failure-mode name (``brake``, ``coast`` or ``prop-loss``; ``prop_loss`` is accepted)."""
    text = str(mode).strip().lower().replace("_", "-")
    if text not in FAILURE_MODES:
        raise InputError(f"failure mode must be one of {', '.join(FAILURE_MODES)}, got {mode!r}")
    return text


@dataclass(frozen=True)
class MotorFailure:
    """One rotor failure.

    Parameters
    ----------
    motor : int
        1-based motor number.
    time : float
        Failure time T, s (>= 0, relative to the start of the run).
    slew : float or None
        Falling slew of the failure factor, 1/s (> 0); ``None`` = abrupt (one plant step).
    mode : {"brake", "coast", "prop-loss"}
        What the failed rotor does (module docstring); ``prop-loss`` is always abrupt.
    """

    motor: int
    time: float
    slew: float | None = None
    mode: str = DEFAULT_FAILURE_MODE

    def __post_init__(self):
        """Validate motor number, time, slew and mode."""
        object.__setattr__(self, "mode", parse_failure_mode(self.mode))
        if isinstance(self.motor, bool) or not isinstance(self.motor, int | np.integer):
            raise InputError(f"failure: motor must be an integer motor number, got {self.motor!r}")
        if not (isinstance(self.time, int | float) and math.isfinite(self.time)) or self.time < 0:
            raise InputError(f"failure of motor {self.motor}: time must be finite and >= 0, got {self.time!r}")
        if self.slew is not None and (
            not isinstance(self.slew, int | float) or not math.isfinite(self.slew) or self.slew <= 0
        ):
            raise InputError(f"failure of motor {self.motor}: slew must be finite and > 0, got {self.slew!r}")
        if self.mode == "prop-loss" and self.slew is not None:
            raise InputError(f"failure of motor {self.motor}: a propeller loss is abrupt (no slew)")

    @property
    def abrupt(self) -> bool:
        """True for an abrupt failure (no slew given)."""
        return self.slew is None

    def to_dict(self) -> dict:
        """Return ``{"motor", "time", "slew", "mode"}`` (slew None when abrupt)."""
        return {"motor": int(self.motor), "time": float(self.time), "slew": self.slew, "mode": self.mode}

    def __str__(self) -> str:
        """Return the ``M@T[:SLEW][:MODE]`` form accepted by :func:`parse_failure` (the brake mode unwritten)."""
        text = f"{self.motor}@{self.time:g}" + ("" if self.slew is None else f":{self.slew:g}")
        return text if self.mode == DEFAULT_FAILURE_MODE else f"{text}:{self.mode}"


def parse_failure(text: str, default_mode: str = DEFAULT_FAILURE_MODE) -> MotorFailure:
    """Parse the CLI form ``M@T[:SLEW][:MODE]`` into a :class:`MotorFailure`.

    Parameters
    ----------
    text : str
        ``"3@2.0"`` fails motor 3 abruptly at 2 s; ``"3@2.0:0.2"`` ramps its failure factor down at 0.2 /s
        from 2 s on; ``"3@2.0:coast"`` and ``"3@2.0:0.2:coast"`` name the failure mode too. The motor number
        is checked against a vehicle by :func:`validate_failures`.
    default_mode : str
        Mode of a failure that names none (``brake`` unless a ``--failure-mode`` default says otherwise).

    Returns
    -------
    MotorFailure
        The validated failure (motor number not yet checked against a vehicle).
    """
    m = _FAIL_RE.match(str(text))
    if not m:
        raise InputError(f"--fail: expected M@T[:SLEW][:MODE] (e.g. 3@2.0, 3@2.0:0.2 or 3@2.0:coast), got {text!r}")
    try:
        motor = int(m.group(1))
    except ValueError:
        raise InputError(f"--fail {text}: {m.group(1)!r} is not a motor number") from None
    try:
        t = float(m.group(2))
    except ValueError:
        raise InputError(f"--fail {text}: the failure time must be a number") from None
    slew, mode = None, None
    for part in [p.strip() for p in m.group(3).split(":")[1:]]:
        try:
            value = float(part)
        except ValueError:
            if mode is not None:
                raise InputError(f"--fail {text}: more than one failure mode") from None
            if part.lower().replace("_", "-") not in FAILURE_MODES:
                raise InputError(
                    f"--fail {text}: {part!r} is neither a slew nor a failure mode ({', '.join(FAILURE_MODES)})"
                ) from None
            mode = parse_failure_mode(part)
            continue
        if slew is not None or mode is not None:
            raise InputError(f"--fail {text}: expected M@T[:SLEW][:MODE] (the slew before the mode)")
        slew = value
    if not math.isfinite(t) or t < 0:
        raise InputError(f"--fail {text}: failure time must be a finite number >= 0 s")
    if slew is not None and (not math.isfinite(slew) or slew <= 0):
        raise InputError(f"--fail {text}: slew must be finite and > 0 (1/s); omit it for an abrupt failure")
    return MotorFailure(motor, t, slew, mode or parse_failure_mode(default_mode))


def validate_failures(failures: Iterable, n_rotors: int) -> tuple[MotorFailure, ...]:
    """Check motor numbers against the vehicle and reject a motor listed twice.

    Accepts :class:`MotorFailure` objects, ``"M@T[:S][:MODE]"`` strings, or ``(motor, time[, slew[, mode]])``
    tuples. Returns the failures sorted by time, then motor.

    Parameters
    ----------
    failures : iterable of MotorFailure, str or tuple
        The failures (times in s, slews in 1/s, 1-based motor numbers).
    n_rotors : int
        Number of rotors of the vehicle (valid motors are 1..n_rotors).

    Returns
    -------
    tuple of MotorFailure
        The failures sorted by time, then motor.
    """
    out = []
    seen = set()
    for f in failures:
        if isinstance(f, str):
            f = parse_failure(f)
        elif not isinstance(f, MotorFailure):
            try:
                f = MotorFailure(*f)
            except TypeError:
                raise InputError(
                    f"failure: expected 'M@T[:S][:MODE]' or (motor, time[, slew[, mode]]), got {f!r}"
                ) from None
        if not 1 <= int(f.motor) <= n_rotors:
            raise InputError(f"failure: unknown motor {f.motor} (the vehicle has motors 1..{n_rotors})")
        if f.motor in seen:
            raise InputError(f"failure: motor {f.motor} listed twice")
        seen.add(f.motor)
        out.append(f)
    return tuple(sorted(out, key=lambda f: (f.time, f.motor)))


def failure_arrays(failures: Iterable[MotorFailure], n_rotors: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-motor ``(times, slews)`` arrays (0-based motor index) for :func:`failure_factor_expr`.

    A motor that never fails gets time 1e9 s and slew 0 (factor identically 1); an abrupt failure gets
    slew :data:`ABRUPT_SLEW`.

    Parameters
    ----------
    failures : iterable of MotorFailure (or the forms :func:`validate_failures` accepts)
        The failures.
    n_rotors : int
        Number of rotors of the vehicle.

    Returns
    -------
    times : (n_rotors,) ndarray
        Failure time ``T_i`` per motor, s.
    slews : (n_rotors,) ndarray
        Falling slew ``S_i`` of the failure factor per motor, 1/s.
    """
    times = np.full(n_rotors, _NEVER_TIME)
    slews = np.zeros(n_rotors)
    for f in validate_failures(failures, n_rotors):
        times[f.motor - 1] = f.time
        slews[f.motor - 1] = ABRUPT_SLEW if f.slew is None else f.slew
    return times, slews


def failure_modes(failures: Iterable[MotorFailure], n_rotors: int) -> tuple[str, ...]:
    """Per-motor failure modes (0-based motor index; ``brake`` for a motor that never fails).

    The tuple is a structural key: runs whose modes are all ``brake`` use the plant expressions of paper
    Eq. 7 unchanged.

    Parameters
    ----------
    failures : iterable of MotorFailure (or the forms :func:`validate_failures` accepts)
        The failures.
    n_rotors : int
        Number of rotors of the vehicle.

    Returns
    -------
    tuple of str
        One of :data:`FAILURE_MODES` per motor (0-based).
    """
    modes = [DEFAULT_FAILURE_MODE] * n_rotors
    for f in validate_failures(failures, n_rotors):
        modes[f.motor - 1] = f.mode
    return tuple(modes)


def failure_effects(modes, factor):
    """Per-rotor duty factor, motor-torque factor and attached-propeller fraction of the failure factor.

    Parameters
    ----------
    modes : sequence of str
        Per-motor failure mode (:func:`failure_modes`).
    factor : casadi or array, (n,)
        Failure factors ``f_i`` in [0, 1] (1 = healthy).

    Returns
    -------
    duty, torque, attached : list of n expressions or None
        ``None`` entries mean 1 (no operation is inserted, so an all-brake vehicle keeps the expressions of
        paper Eq. 7 bit for bit): brake ``(f^2, None, None)``, coast ``(f^2, f^2, None)``, prop-loss
        ``(None, None, f^2)``.
    """
    duty, torque, attached = [], [], []
    for i, mode in enumerate(modes):
        f2 = factor[i] ** 2
        duty.append(None if mode == "prop-loss" else f2)
        torque.append(f2 if mode == "coast" else None)
        attached.append(f2 if mode == "prop-loss" else None)
    return duty, torque, attached


def failure_factor_expr(t, times, slews):
    """Symbolic failure factors ``f_i(t) = clip(1 - S_i (t - T_i + eps), 0, 1)`` (CasADi, element-wise).

    ``eps`` = :data:`TIME_EPS` moves the switch 1 ns earlier so that ``t_j = T_i`` up to rounding counts
    as failed (a shift of 1 ns is irrelevant for a ramp). All quantities are finite (no inf * 0).

    Parameters
    ----------
    t : float or casadi expression
        Time, s.
    times : (n,) array or expression
        Failure time ``T_i`` per motor, s (:func:`failure_arrays`).
    slews : (n,) array or expression
        Falling slew ``S_i`` per motor, 1/s (:func:`failure_arrays`).

    Returns
    -------
    casadi expression, (n,)
        Failure factors ``f_i(t)`` in [0, 1] (1 = healthy).
    """
    return ca.fmin(1.0, ca.fmax(0.0, 1.0 - slews * (t - times + TIME_EPS)))


def failure_factor_np(t, times, slews) -> np.ndarray:
    """NumPy version of :func:`failure_factor_expr`; ``t`` (N,) -> (N, n).

    Parameters
    ----------
    t : float or (N,) array
        Times, s.
    times : (n,) array
        Failure time ``T_i`` per motor, s (:func:`failure_arrays`).
    slews : (n,) array
        Falling slew ``S_i`` per motor, 1/s (:func:`failure_arrays`).

    Returns
    -------
    (..., n) ndarray
        Failure factors ``f_i(t)`` in [0, 1] per time (rows) and motor (columns).
    """
    t = np.asarray(t, dtype=float)[..., None]
    return np.clip(1.0 - np.asarray(slews) * (t - np.asarray(times) + TIME_EPS), 0.0, 1.0)
