"""Result of the failure OCP: trajectory arrays on the control grid plus metadata (npz + meta.json)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from relaxhover.frames import dcm_from_quat_np
from relaxhover.io import load_npz, save_npz
from relaxhover.plant import StateLayout

__all__ = ["OcpResult", "ARRAY_KEYS"]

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
