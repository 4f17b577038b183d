"""Result of the failure OCP: trajectory arrays on the control grid plus metadata (npz + meta.json)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from decimal import ROUND_HALF_UP, Decimal

import numpy as np

from relaxhover.frames import dcm_from_quat_np
from relaxhover.io import load_npz, save_npz
from relaxhover.plant import StateLayout

__all__ = ["OcpResult", "ARRAY_KEYS", "format_at", "format_loss", "loss_decimals"]

ARRAY_KEYS = ("t", "position_ned", "velocity_ned", "omega_body", "quaternion_bg", "motor_speed", "duty")


@dataclass(frozen=True, eq=False)
class OcpResult:
    """Optimal trajectory of a failure OCP.

    Attributes
    ----------
    t : (N+1,) ndarray
        Grid times, s (failure at t = 0).
    state : (N+1, 13+n) ndarray
        Plant states on the grid (:class:`relaxhover.plant.StateLayout` order).
    duty : (N, n) ndarray
        Duty cycles; ``duty[k]`` is held on ``[t[k], t[k+1])`` (failed rotors 0).
    meta : dict
        Solver status, iterations, timings, objective, ``max_altitude_loss`` (m, positive = down),
        terminal residuals, re-simulation check, horizon, intervals, initialization strategy,
        gyro sign, vehicle (the ``meta.json`` content).
    resim_state : (N+1, 13+n) ndarray, optional
        Fine open-loop re-simulation of ``duty`` (validation).
    """

    t: np.ndarray
    state: np.ndarray
    duty: np.ndarray
    meta: dict = field(default_factory=dict)
    resim_state: np.ndarray | None = None

    @property
    def layout(self) -> StateLayout:
        """State layout of the plant (rotor count from the state width)."""
        return StateLayout(self.state.shape[1] - 13)

    @property
    def max_altitude_loss(self) -> float:
        """Largest ``z(t) - z(0)`` on the grid, m (NED z is down)."""
        z = self.state[:, self.layout.position_ned.start + 2]
        return float(np.max(z - z[0]))

    @property
    def converged(self) -> bool:
        """Whether the solve succeeded (``meta["success"]``: IPOPT reported success)."""
        return bool(self.meta.get("success", False))

    def arrays(self) -> dict:
        """Return the npz arrays (``ARRAY_KEYS`` plus ``state`` and, if present, ``resim_state``)."""
        lay = self.layout
        x = self.state
        m = dcm_from_quat_np(x[:, lay.quaternion_bg])
        v_ned = np.einsum("kji,kj->ki", m, x[:, lay.velocity_body])
        out = {
            "t": self.t,
            "position_ned": x[:, lay.position_ned],
            "velocity_ned": v_ned,
            "omega_body": x[:, lay.omega_body],
            "quaternion_bg": x[:, lay.quaternion_bg],
            "motor_speed": x[:, lay.rotor_speed],
            "duty": self.duty,
            "state": x,
        }
        if self.resim_state is not None:
            out["resim_state"] = self.resim_state
        return out

    def to_npz(self, path):
        """Write ``path`` (.npz) and the matching ``.meta.json`` atomically."""
        return save_npz(path, self.arrays(), self.meta)

    @classmethod
    def from_npz(cls, path) -> OcpResult:
        """Read a file written by :meth:`to_npz`."""
        arrays, meta = load_npz(path)
        return cls(
            t=arrays["t"], state=arrays["state"], duty=arrays["duty"], meta=meta, resim_state=arrays.get("resim_state")
        )


def _decimal(value) -> Decimal:
    """Return the shortest decimal that reads back as the float ``value`` (0.03 is 0.03, not 0.0299...)."""
    return Decimal(repr(float(value)))


def loss_decimals(uncertainty: float) -> int:
    """Decimal places of a loss stated with ``uncertainty`` (m); negative: rounded to tens, hundreds, ...

    The rule (docs/ocp.md, "Accuracy of the optimal loss"): the uncertainty keeps two significant digits if its
    first significant digit is 1 and one otherwise (0.139 -> 0.14, 0.03 -> 0.03, 3.5 -> 4, 35 -> 40); the loss is
    rounded to the same decimal place.

    Raises
    ------
    ValueError
        ``uncertainty`` is not a finite positive number.
    """
    try:
        ok = math.isfinite(float(uncertainty)) and float(uncertainty) > 0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"an uncertainty must be a finite positive number, got {uncertainty!r}")
    u = _decimal(uncertainty)
    e = u.adjusted()  # power of ten of the first significant digit
    first = int(u.scaleb(-e))
    return (2 if first == 1 else 1) - 1 - e


def _rounded(value, decimals: int) -> Decimal:
    r = _decimal(value).quantize(Decimal(1).scaleb(-decimals), rounding=ROUND_HALF_UP)
    return abs(r) if r == 0 else r  # no "-0.00"


def _text(r: Decimal, decimals: int) -> str:
    return f"{r:.{decimals}f}" if decimals > 0 else str(int(r))


def format_loss(loss: float, uncertainty: float, unit: str = "m", pm: str = "+-") -> str:
    """``"5.46 +- 0.14 m"``: a loss with its uncertainty, both rounded to the accuracy (:func:`loss_decimals`).

    Both numbers are rounded half up (174.98 +- 3.5 -> ``"175 +- 4 m"``; 0.0 +- 0.03 -> ``"0.00 +- 0.03 m"``);
    a loss that rounds to zero is written without a sign. ``pm`` is the separator (``"±"`` in a report),
    ``unit`` follows after a space (empty: none).

    Parameters
    ----------
    loss : float
        The loss (in ``unit``; m for an altitude loss).
    uncertainty : float
        Its uncertainty, same unit (> 0).
    unit : str
        Unit written after the numbers; empty: none.
    pm : str
        Separator between the loss and the uncertainty.

    Returns
    -------
    str
        ``"<loss> <pm> <uncertainty> <unit>"``.

    Raises
    ------
    ValueError
        ``uncertainty`` is not a finite positive number, or ``loss`` is not finite.
    """
    if not math.isfinite(float(loss)):
        raise ValueError(f"a loss must be finite, got {loss!r}")
    d = loss_decimals(uncertainty)
    text = f"{_text(_rounded(loss, d), d)} {pm} {_text(_rounded(uncertainty, d), d)}"
    return f"{text} {unit}" if unit else text


def format_at(value: float, decimals: int) -> str:
    """``value`` rounded half up to ``decimals`` places (:func:`loss_decimals`), e.g. the parts of an uncertainty.

    Parameters
    ----------
    value : float
        The number (its shortest decimal representation is rounded).
    decimals : int
        Decimal places; zero or negative: an integer, rounded to tens, hundreds, ... when negative.

    Returns
    -------
    str
        The rounded number (no ``"-0"``).
    """
    return _text(_rounded(value, decimals), decimals)
