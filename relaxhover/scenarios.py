"""Named simulation scenarios (docs/model.md §M13) and stick-input schedules.

All scenarios start in the healthy static hover trim at t = 0 (position = NED origin, level, rotors at the
trim speed; the controller initialised on that state), with the stick inputs zero unless stated.

=======================  =================================================  ===========  ==========
name                     failures (motor @ time, abrupt)                    Gamma        duration
=======================  =================================================  ===========  ==========
``hover``                none                                               vehicle's    5 s
``double``               2 @ 1 s, 4 @ 1 s (the two CCW rotors of minnie)    0.0019       8 s
``fig7``                 2 @ 1 s, 4 @ 1 s, 3 @ 2 s (paper Fig. 7 caption)   0.0019       10 s
``triple-simultaneous``  2, 3, 4 @ 1 s                                      0.0019       10 s
``square``               2 @ 1 s, 4 @ 1 s; 5 m square by sticks (Fig. 9)    2.898e-3     30 s
=======================  =================================================  ===========  ==========

Gamma (N m s/rad, all three axes) is the paper's Fig. 7 value 0.0019 (docs/model.md §M13); ``double`` uses the
same value so that it is the first phase of ``fig7``. ``square`` uses rate_damp 1.2, Gamma = 2.898e-3 (docs/model.md
§M8, "like in cardboard flight test"). The failing motor numbers are those of the paper (minnie numbering);
a vehicle with fewer rotors rejects them with an InputError.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import InputError
from .failures import MotorFailure

__all__ = ["StickSchedule", "Scenario", "SCENARIOS", "get_scenario", "square_sticks"]


@dataclass(frozen=True, eq=False)
class StickSchedule:
    """Zero-order-hold stick inputs (docs/model.md §M13, ``interpHold``).

    The value at time t is the row of the last breakpoint ``<= t`` (the first row before the first
    breakpoint). Channels (dimensionless, in [-1, 1]): 1 lateral (East), 2 pitch (the controller uses
    ``fwd = -ch2``, so a negative ch2 commands North), 3 yaw rate, 4 throttle.

    Parameters
    ----------
    times : (m,) array, s, strictly increasing
        Breakpoint times.
    values : (m, 4) array
        Stick values from each breakpoint on (dimensionless, in [-1, 1]; channels above).
    """

    times: np.ndarray
    values: np.ndarray

    def __post_init__(self):
        """Validate shapes, finiteness, increasing times and stick range."""
        t = np.atleast_1d(np.asarray(self.times, dtype=float))
        v = np.atleast_2d(np.asarray(self.values, dtype=float))
        if t.ndim != 1 or t.size < 1 or v.shape != (t.size, 4):
            raise InputError(f"stick schedule: need m times and (m, 4) values, got {t.shape} and {v.shape}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise InputError("stick schedule: times and values must be finite")
        if np.any(np.diff(t) <= 0):
            raise InputError("stick schedule: breakpoint times must be strictly increasing")
        if np.any(np.abs(v) > 1):
            raise InputError("stick schedule: stick values must lie in [-1, 1]")
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "values", v)

    def at(self, t) -> np.ndarray:
        """Stick values at times ``t`` (N,) -> (N, 4)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        idx = np.clip(np.searchsorted(self.times, t + 1e-9, side="right") - 1, 0, None)
        return self.values[idx]

    def to_dict(self) -> dict:
        """Return ``{"times", "values"}`` as lists."""
        return {"times": self.times.tolist(), "values": self.values.tolist()}

    @classmethod
    def zero(cls) -> StickSchedule:
        """Return the schedule with all sticks at zero."""
        return cls(np.array([0.0]), np.zeros((1, 4)))


def square_sticks() -> StickSchedule:
    """Return the 5 m square of the paper's Fig. 9 (docs/model.md §M13): 2 m/s East, North, West, South, 2.5 s each."""
    t = np.array([0.0, 5.0, 7.5, 10.0, 12.5, 15.0, 17.5, 20.0, 22.5, 25.0])
    v = np.zeros((t.size, 4))
    v[:, 0] = 0.365 * np.array([0, 1, 0, 0, 0, -1, 0, 0, 0, 0])
    v[:, 1] = 0.365 * np.array([0, 0, 0, -1, 0, 0, 0, 1, 0, 0])
    return StickSchedule(t, v)


@dataclass(frozen=True)
class Scenario:
    """A named run: failures, damping override, default duration and stick inputs.

    Attributes
    ----------
    name : str
    failures : tuple of MotorFailure
    damping : float or None
        Gamma in N m s/rad (all axes); None = the vehicle file's value.
    duration : float
        Default run length, s.
    sticks : StickSchedule or None
        None = all sticks zero.
    description : str
    """

    name: str
    failures: tuple = ()
    damping: float | None = None
    duration: float = 5.0
    sticks: StickSchedule | None = field(default=None, compare=False)
    description: str = ""

    def to_dict(self) -> dict:
        """Return the scenario as a JSON-ready dict."""
        return {
            "name": self.name,
            "failures": [f.to_dict() for f in self.failures],
            "damping": self.damping,
            "duration": self.duration,
            "sticks": None if self.sticks is None else self.sticks.to_dict(),
            "description": self.description,
        }


GAMMA_FIG7 = 0.0019
GAMMA_SQUARE = 2.898e-3

SCENARIOS = {
    "hover": Scenario("hover", (), None, 5.0, None, "healthy hover, no failure"),
    "double": Scenario(
        "double",
        (MotorFailure(2, 1.0), MotorFailure(4, 1.0)),
        GAMMA_FIG7,
        8.0,
        None,
        "opposing motors 2 and 4 fail abruptly at 1 s",
    ),
    "fig7": Scenario(
        "fig7",
        (MotorFailure(2, 1.0), MotorFailure(4, 1.0), MotorFailure(3, 2.0)),
        GAMMA_FIG7,
        10.0,
        None,
        "paper Fig. 7: motors 2 and 4 fail at 1 s, motor 3 at 2 s, Gamma = 0.0019",
    ),
    "triple-simultaneous": Scenario(
        "triple-simultaneous",
        (MotorFailure(2, 1.0), MotorFailure(3, 1.0), MotorFailure(4, 1.0)),
        GAMMA_FIG7,
        10.0,
        None,
        "motors 2, 3 and 4 fail abruptly at the same time (1 s), Gamma = 0.0019",
    ),
    "square": Scenario(
        "square",
        (MotorFailure(2, 1.0), MotorFailure(4, 1.0)),
        GAMMA_SQUARE,
        30.0,
        square_sticks(),
        "paper Fig. 9: motors 2 and 4 fail at 1 s, then a 5 m square flown with the sticks, Gamma = 2.898e-3",
    ),
}


def get_scenario(name) -> Scenario:
    """Look up a scenario by name (a :class:`Scenario` is returned unchanged)."""
    if isinstance(name, Scenario):
        return name
    try:
        return SCENARIOS[str(name)]
    except KeyError:
        raise InputError(f"unknown scenario {name!r} (choose from {', '.join(SCENARIOS)})") from None
