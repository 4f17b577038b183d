"""Summary metrics of a closed-loop run and the documented "lost" criterion.

Frames and signs: positions are NED (z positive down), so an altitude *loss* is ``z(t) - z(0) > 0``.
Body rates ``Omega = [p, q, r]`` are FRD, rad/s. The thrust axis is the rotor thrust direction ``-z_b``
expressed in NED; it points up when its NED z-component is negative.

Lost criterion (:class:`LossCriteria`, checked in this order, the first that applies is the reason):

1. ``non-finite state``: any recorded state entry is NaN/inf (the integration blew up);
2. ``altitude loss``: ``max_altitude_loss > max_altitude_loss_m`` (default 10 m: the paper's Fig. 7 recovery
   stays within ~2 m, a crash from 15 m is far beyond);
3. ``inverted``: the thrust axis points below the horizon (NED z-component > 0) for longer than
   ``inverted_time_s`` without interruption (default 0.5 s; a recovering vehicle only passes through such
   attitudes briefly, a tumbling one stays or keeps returning there; with a spin of ~20-50 rad/s a tumble
   about a horizontal axis yields many such intervals but the relaxed hover none);
4. ``sinking``: the mean downward NED velocity over the last second exceeds ``sink_rate_mps``
   (default 1 m/s: the vehicle has not re-established altitude hold by the end of the run).

``recovered`` in the reports means ``not lost``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["LossCriteria", "summarize", "SUMMARY_KEYS"]

SUMMARY_KEYS = (
    "max_altitude_loss",
    "final_altitude_offset",
    "max_horizontal_deviation",
    "max_abs_rates",
    "first_gyro_saturation_time",
    "gyro_saturated_time",
    "gyro_range_deg_s",
    "steady_spin_rate",
    "lost",
    "lost_reason",
    "wls_not_converged_steps",
)


@dataclass(frozen=True)
class LossCriteria:
    """Thresholds of the lost criterion (see the module docstring).

    Attributes
    ----------
    max_altitude_loss_m : float
        m, default 10.
    inverted_time_s : float
        s, default 0.5.
    sink_rate_mps : float
        m/s (positive down), default 1.
    """

    max_altitude_loss_m: float = 10.0
    inverted_time_s: float = 0.5
    sink_rate_mps: float = 1.0


def _longest_run(mask: np.ndarray, t: np.ndarray) -> tuple[float, float | None]:
    """Longest contiguous True interval of ``mask`` on grid ``t``: (length s, start time)."""
    best, start_best = 0.0, None
    start = None
    for i, m in enumerate(mask):
        if m and start is None:
            start = i
        if start is not None and (not m or i == len(mask) - 1):
            end = i if m else i - 1
            length = t[end] - t[start] + (t[1] - t[0] if len(t) > 1 else 0.0)
            if length > best:
                best, start_best = float(length), float(t[start])
            start = None
    return best, start_best


def summarize(result, gyro_range_deg_s: float = 2000.0, criteria: LossCriteria | None = None) -> dict:
    """Summary metrics of a :class:`~relaxhover.simulate.SimulationResult` (or any object with its arrays).

    Parameters
    ----------
    result : SimulationResult
        Uses ``t``, ``position_ned``, ``velocity_ned``, ``omega_body``, ``thrust_axis_ned`` and
        ``wls_converged``.
    gyro_range_deg_s : float
        Measurement range of the gyro, deg/s (default 2000, a common MEMS full scale).
    criteria : LossCriteria, optional

    Returns
    -------
    dict
        ``max_altitude_loss`` (m, positive = below the start altitude), ``final_altitude_offset`` (m, final
        altitude minus start altitude, positive = above the start), ``max_horizontal_deviation`` (m, from the
        start position), ``max_abs_rates`` ([p, q, r] rad/s), ``first_gyro_saturation_time`` (s, first time
        |p|, |q| or |r| exceeds the gyro range; None if never), ``gyro_saturated_time`` (s, total time with
        some rate beyond the range, samples times Ts), ``gyro_range_deg_s``, ``steady_spin_rate``
        (rad/s, mean of ||Omega|| over the last second), ``lost`` (bool), ``lost_reason`` (str or None),
        ``wls_not_converged_steps`` (int). Metrics are computed over the finite part of the run.
    """
    crit = criteria or LossCriteria()
    t = np.asarray(result.t, dtype=float)
    pos = np.asarray(result.position_ned, dtype=float)
    om = np.asarray(result.omega_body, dtype=float)
    vel = np.asarray(result.velocity_ned, dtype=float)
    axis = np.asarray(result.thrust_axis_ned, dtype=float)
    finite = np.all(np.isfinite(np.hstack([pos, om, vel, axis])), axis=1)
    n_ok = int(np.argmin(finite)) if not np.all(finite) else len(t)
    tt, pos, om, vel, axis = t[:n_ok], pos[:n_ok], om[:n_ok], vel[:n_ok], axis[:n_ok]

    out: dict = {"gyro_range_deg_s": float(gyro_range_deg_s)}
    if n_ok == 0:
        out.update(
            max_altitude_loss=None,
            final_altitude_offset=None,
            max_horizontal_deviation=None,
            max_abs_rates=[None, None, None],
            first_gyro_saturation_time=None,
            gyro_saturated_time=None,
            steady_spin_rate=None,
        )
    else:
        dz = pos[:, 2] - pos[0, 2]
        out["max_altitude_loss"] = float(np.max(dz))
        out["final_altitude_offset"] = float(-dz[-1])
        dxy = pos[:, :2] - pos[0, :2]
        out["max_horizontal_deviation"] = float(np.max(np.hypot(dxy[:, 0], dxy[:, 1])))
        out["max_abs_rates"] = np.max(np.abs(om), axis=0).tolist()
        sat = np.max(np.abs(om), axis=1) > np.deg2rad(gyro_range_deg_s)
        out["first_gyro_saturation_time"] = float(tt[np.argmax(sat)]) if np.any(sat) else None
        out["gyro_saturated_time"] = float(np.sum(sat) * (tt[1] - tt[0])) if len(tt) > 1 else 0.0
        last = tt >= tt[-1] - 1.0
        out["steady_spin_rate"] = float(np.mean(np.linalg.norm(om[last], axis=1)))
    conv = np.asarray(getattr(result, "wls_converged", np.ones(len(t))))
    out["wls_not_converged_steps"] = int(np.sum(conv[:n_ok] < 0.5))

    reason = None
    if n_ok < len(t):
        reason = f"non-finite state from t = {t[n_ok]:.4f} s"
    elif out["max_altitude_loss"] > crit.max_altitude_loss_m:
        k = int(np.argmax(pos[:, 2] - pos[0, 2] > crit.max_altitude_loss_m))
        reason = f"altitude loss above {crit.max_altitude_loss_m:g} m (from t = {tt[k]:.3f} s)"
    else:
        length, start = _longest_run(axis[:, 2] > 0.0, tt)
        if length > crit.inverted_time_s:
            reason = f"thrust axis below the horizon for {length:.2f} s (from t = {start:.3f} s)"
        else:
            last = tt >= tt[-1] - 1.0
            sink = float(np.mean(vel[last, 2]))
            if sink > crit.sink_rate_mps:
                reason = f"still sinking at {sink:.2f} m/s over the last second"
    out["lost"] = reason is not None
    out["lost_reason"] = reason
    out["criteria"] = asdict(crit)
    return out
