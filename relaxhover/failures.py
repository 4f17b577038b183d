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

_FAIL_RE = re.compile(r"^\s*([^@:\s]+)\s*@\s*([^@:\s]+)\s*(?::\s*([^@:\s]+)\s*)?$")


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
    """

    motor: int
    time: float
    slew: float | None = None

    def __post_init__(self):
        """Validate motor number, time and slew."""
        if isinstance(self.motor, bool) or not isinstance(self.motor, int | np.integer):
            raise InputError(f"failure: motor must be an integer motor number, got {self.motor!r}")
        if not (isinstance(self.time, int | float) and math.isfinite(self.time)) or self.time < 0:
            raise InputError(f"failure of motor {self.motor}: time must be finite and >= 0, got {self.time!r}")
        if self.slew is not None and (
            not isinstance(self.slew, int | float) or not math.isfinite(self.slew) or self.slew <= 0
        ):
            raise InputError(f"failure of motor {self.motor}: slew must be finite and > 0, got {self.slew!r}")

    @property
    def abrupt(self) -> bool:
        """True for an abrupt failure (no slew given)."""
        return self.slew is None

    def to_dict(self) -> dict:
        """Return ``{"motor", "time", "slew"}`` (slew None when abrupt)."""
        return {"motor": int(self.motor), "time": float(self.time), "slew": self.slew}

    def __str__(self) -> str:
        """Return the ``M@T[:SLEW]`` form accepted by :func:`parse_failure`."""
        return f"{self.motor}@{self.time:g}" + ("" if self.slew is None else f":{self.slew:g}")


def parse_failure(text: str) -> MotorFailure:
    """Parse the CLI form ``M@T`` (abrupt) or ``M@T:SLEW`` into a :class:`MotorFailure`.

    Examples: ``"3@2.0"`` fails motor 3 abruptly at 2 s; ``"3@2.0:0.2"`` ramps its failure factor down
    at 0.2 /s from 2 s on. The motor number is checked against a vehicle by :func:`validate_failures`.
    """
    m = _FAIL_RE.match(str(text))
    if not m:
        raise InputError(f"--fail: expected M@T or M@T:SLEW (e.g. 3@2.0 or 3@2.0:0.2), got {text!r}")
    try:
        motor = int(m.group(1))
    except ValueError:
        raise InputError(f"--fail {text}: {m.group(1)!r} is not a motor number") from None
    try:
        t = float(m.group(2))
        slew = None if m.group(3) is None else float(m.group(3))
    except ValueError:
        raise InputError(f"--fail {text}: time and slew must be numbers") from None
    if not math.isfinite(t) or t < 0:
        raise InputError(f"--fail {text}: failure time must be a finite number >= 0 s")
    if slew is not None and (not math.isfinite(slew) or slew <= 0):
        raise InputError(f"--fail {text}: slew must be finite and > 0 (1/s); omit it for an abrupt failure")
    return MotorFailure(motor, t, slew)


def validate_failures(failures: Iterable, n_rotors: int) -> tuple[MotorFailure, ...]:
    """Check motor numbers against the vehicle and reject a motor listed twice.

    Accepts :class:`MotorFailure` objects, ``"M@T[:S]"`` strings, or ``(motor, time[, slew])`` tuples.
    Returns the failures sorted by time, then motor.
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
                raise InputError(f"failure: expected 'M@T[:S]' or (motor, time[, slew]), got {f!r}") from None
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
    """
    times = np.full(n_rotors, _NEVER_TIME)
    slews = np.zeros(n_rotors)
    for f in validate_failures(failures, n_rotors):
        times[f.motor - 1] = f.time
        slews[f.motor - 1] = ABRUPT_SLEW if f.slew is None else f.slew
    return times, slews


def failure_factor_expr(t, times, slews):
    """Symbolic failure factors ``f_i(t) = clip(1 - S_i (t - T_i + eps), 0, 1)`` (CasADi, element-wise).

    ``eps`` = :data:`TIME_EPS` moves the switch 1 ns earlier so that ``t_j = T_i`` up to rounding counts
    as failed (a shift of 1 ns is irrelevant for a ramp). All quantities are finite (no inf * 0).
    """
    return ca.fmin(1.0, ca.fmax(0.0, 1.0 - slews * (t - times + TIME_EPS)))


def failure_factor_np(t, times, slews) -> np.ndarray:
    """NumPy version of :func:`failure_factor_expr`; ``t`` (N,) -> (N, n)."""
    t = np.asarray(t, dtype=float)[..., None]
    return np.clip(1.0 - np.asarray(slews) * (t - np.asarray(times) + TIME_EPS), 0.0, 1.0)
