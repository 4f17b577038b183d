"""The result of a closed-loop run: time histories at the controller instants, stored as npz + meta.json.

:class:`SimulationResult` is what :func:`relaxhover.simulate.simulate` and
:func:`relaxhover.simulate.run_closed_loop` return (frames: NED world, FRD body; SI units).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InputError
from .io import load_npz, save_npz
from .metrics import summarize

__all__ = ["NPZ_KEYS", "NPZ_OPTIONAL", "SimulationResult"]

#: Arrays of a stored result.
NPZ_KEYS = (
    "t",
    "position_ned",
    "velocity_ned",
    "velocity_body",
    "omega_body",
    "quaternion_bg",
    "motor_speed",
    "duty_command",
    "duty_applied",
    "failure_factor",
    "thrust_axis_ned",
    "delta_w_z",
    "wls_iterations",
    "wls_converged",
    "controller_diag",
)
#: Optional arrays (absent from files written before they existed).
NPZ_OPTIONAL = ("omega_measured",)


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Time histories of a closed-loop run, sampled at the controller instants ``t_k``.

    Attributes
    ----------
    t : (N,) s
    position_ned : (N, 3) m, NED (z down)
    velocity_ned : (N, 3) m/s, NED
    velocity_body : (N, 3) m/s, FRD
    omega_body : (N, 3) rad/s, body rates [p, q, r] (FRD)
    quaternion_bg : (N, 4) q_bg, scalar first
    motor_speed : (N, n) rad/s
    duty_command : (N, n) controller output (before the failure factor)
    duty_applied : (N, n) duty applied to the plant at t_k (command times f(t_k)^2)
    failure_factor : (N, n) f(t_k)
    thrust_axis_ned : (N, 3) unit thrust direction -z_b in NED (z < 0: up)
    delta_w_z : (N,) adaptive vertical weight of paper Eq. (28)
    wls_iterations : (N,) active-set iterations of the allocation
    wls_converged : (N,) 1 if the allocation converged within the iteration cap
    controller_diag : (N, nd) all controller diagnostics (names in ``meta["diag_names"]``)
    omega_measured : (N, 3) rad/s, the gyro reading fed to the controller at t_k (None if not recorded)
    meta : dict
        Options, vehicle, gyro sign, failures, timings, versions, ``summary`` (see :mod:`relaxhover.metrics`).
    """

    t: np.ndarray
    position_ned: np.ndarray
    velocity_ned: np.ndarray
    velocity_body: np.ndarray
    omega_body: np.ndarray
    quaternion_bg: np.ndarray
    motor_speed: np.ndarray
    duty_command: np.ndarray
    duty_applied: np.ndarray
    failure_factor: np.ndarray
    thrust_axis_ned: np.ndarray
    delta_w_z: np.ndarray
    wls_iterations: np.ndarray
    wls_converged: np.ndarray
    controller_diag: np.ndarray
    omega_measured: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    @property
    def summary(self) -> dict:
        """Summary metrics stored at creation (``meta["summary"]``), recomputed if absent."""
        return self.meta.get("summary") or summarize(self)

    def diag(self, name: str) -> np.ndarray:
        """One controller diagnostic by name."""
        names = list(self.meta.get("diag_names", []))
        if name not in names:
            raise KeyError(f"no controller diagnostic {name!r} (have {names})")
        return self.controller_diag[:, names.index(name)]

    def to_npz(self, path) -> Path:
        """Write ``path`` (.npz, keys :data:`NPZ_KEYS`) and ``path.meta.json`` atomically."""
        arrays = {k: getattr(self, k) for k in NPZ_KEYS}
        arrays.update({k: getattr(self, k) for k in NPZ_OPTIONAL if getattr(self, k) is not None})
        return save_npz(path, arrays, self.meta)

    @classmethod
    def from_npz(cls, path) -> SimulationResult:
        """Load a result written by ``to_npz`` (npz + meta.json) from ``path``.

        Raises
        ------
        InputError
            If the file lacks an array of a simulation result.
        """
        arrays, meta = load_npz(path)
        missing = [k for k in NPZ_KEYS if k not in arrays]
        if missing:
            raise InputError(f"{path}: not a relaxhover simulation result (missing {', '.join(missing)})")
        extra = {k: arrays[k] for k in NPZ_OPTIONAL if k in arrays}
        return cls(**{k: arrays[k] for k in NPZ_KEYS}, **extra, meta=meta)
