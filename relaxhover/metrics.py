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

__all__ = [
    "LossCriteria",
    "summarize",
    "SUMMARY_KEYS",
    "StreamingSummary",
    "ned_z_components",
    "METRIC_STATE",
    "metric_state0",
    "summary_from_metric_state",
]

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


def no_finite_sample() -> dict:
    """Return the metrics of a run without a single finite sample (non-finite state from t = 0), all None."""
    return {
        "max_altitude_loss": None,
        "final_altitude_offset": None,
        "max_horizontal_deviation": None,
        "max_abs_rates": [None, None, None],
        "first_gyro_saturation_time": None,
        "gyro_saturated_time": None,
        "steady_spin_rate": None,
    }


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
        Thresholds of the lost criterion (default :class:`LossCriteria`).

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
        out.update(no_finite_sample())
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


class StreamingSummary:
    """The metrics of :func:`summarize` for ``R`` runs at once, fed chunk by chunk (no full histories).

    Feed the records of consecutive samples with :meth:`update`; :meth:`result` returns, per run, the
    same dict as :func:`summarize` would for the full history (same formulas; the last-second window is
    kept in a tail buffer). Samples from the first non-finite one on are ignored, as in :func:`summarize`.

    Parameters
    ----------
    runs : int
        Number of runs ``R``.
    ts : float
        Sample interval, s (records at ``t_k = k ts``).
    n_samples : int
        Total number of samples of each run.
    gyro_range_deg_s : float or (R,) array
        Gyro measurement range per run, deg/s.
    criteria : LossCriteria, optional
        Thresholds of the lost criterion (default :class:`LossCriteria`).
    """

    def __init__(self, runs, ts, n_samples, gyro_range_deg_s=2000.0, criteria=None):
        self.runs, self.ts, self.n = int(runs), float(ts), int(n_samples)
        self.t_all = np.arange(self.n) * self.ts
        self.crit = criteria or LossCriteria()
        self.range_deg_s = np.broadcast_to(np.asarray(gyro_range_deg_s, dtype=float), (self.runs,)).copy()
        r = self.runs
        self.n_ok = np.full(r, -1, dtype=np.int64)  # first non-finite sample (-1: none yet)
        self.z0 = np.full(r, np.nan)
        self.xy0 = np.full((r, 2), np.nan)
        self.max_dz = np.full(r, -np.inf)
        self.last_dz = np.full(r, np.nan)
        self.first_loss = np.full(r, -1, dtype=np.int64)
        self.max_hor = np.full(r, -np.inf)
        self.max_rates = np.full((r, 3), -np.inf)
        self.first_sat = np.full(r, -1, dtype=np.int64)
        self.n_sat = np.zeros(r, dtype=np.int64)
        self.n_notconv = np.zeros(r, dtype=np.int64)
        self.inv_start = np.full(r, -1, dtype=np.int64)  # start of the open inverted interval
        self.inv_best = np.zeros(r)
        self.inv_best_start = np.full(r, -1, dtype=np.int64)
        self.inv_prev = np.zeros(r, dtype=bool)
        self.tail_len = int(np.ceil(1.0 / self.ts)) + 2
        self.tail_om = np.zeros((r, 0, 3))
        self.tail_vz = np.zeros((r, 0))
        self.tail_start = np.zeros(r, dtype=np.int64)
        self.count = 0
        self._frozen_tail: dict = {}

    def update(self, position, omega, velocity_ned_z, thrust_axis_z, converged):
        """Add the next samples of every run.

        Parameters
        ----------
        position : (R, K, 3) m, NED
        omega : (R, K, 3) rad/s, FRD
        velocity_ned_z : (R, K) m/s (positive down)
        thrust_axis_z : (R, K) NED z of the thrust axis
        converged : (R, K) WLS convergence flag
        """
        r, k = position.shape[:2]
        i0 = self.count
        idx = i0 + np.arange(k)
        fin = np.all(np.isfinite(position), axis=2) & np.all(np.isfinite(omega), axis=2)
        fin &= np.isfinite(velocity_ned_z) & np.isfinite(thrust_axis_z)
        # samples before the first non-finite one (of this or an earlier chunk)
        first_bad = np.where(np.any(~fin, axis=1), np.argmin(fin, axis=1), k)
        limit = np.where(self.n_ok >= 0, np.minimum(self.n_ok - i0, 0), first_bad)
        self.n_ok = np.where((self.n_ok < 0) & (first_bad < k), i0 + first_bad, self.n_ok)
        valid = np.arange(k)[None, :] < limit[:, None]
        if i0 == 0:
            self.z0 = position[:, 0, 2].copy()
            self.xy0 = position[:, 0, :2].copy()
        neg = -np.inf
        all_valid = bool(np.all(limit == k))

        def masked(a, v=valid):
            return a if all_valid else np.where(v, a, neg)

        dz = position[:, :, 2] - self.z0[:, None]
        self.max_dz = np.maximum(self.max_dz, np.max(masked(dz), axis=1))
        has = limit > 0
        last = np.clip(limit - 1, 0, k - 1)
        rows = np.arange(r)
        self.last_dz = np.where(has, dz[rows, last], self.last_dz)
        over = valid & (dz > self.crit.max_altitude_loss_m)
        new_loss = (self.first_loss < 0) & np.any(over, axis=1)
        self.first_loss = np.where(new_loss, i0 + np.argmax(over, axis=1), self.first_loss)
        dxy = position[:, :, :2] - self.xy0[:, None, :]
        hor = np.hypot(dxy[..., 0], dxy[..., 1])
        self.max_hor = np.maximum(self.max_hor, np.max(masked(hor), axis=1))
        aom = np.abs(omega)
        self.max_rates = np.maximum(self.max_rates, np.max(masked(aom, valid[..., None]), axis=1))
        sat = np.max(aom, axis=2) > np.deg2rad(self.range_deg_s)[:, None]
        sat = sat if all_valid else valid & sat
        new_sat = (self.first_sat < 0) & np.any(sat, axis=1)
        self.first_sat = np.where(new_sat, i0 + np.argmax(sat, axis=1), self.first_sat)
        self.n_sat += np.sum(sat, axis=1)
        self.n_notconv += np.sum(valid & (np.asarray(converged) < 0.5), axis=1)
        self._inverted(valid & (thrust_axis_z > 0.0), idx)
        # tail (last second) of the valid samples
        om_c = np.concatenate([self.tail_om, omega], axis=1)
        vz_c = np.concatenate([self.tail_vz, velocity_ned_z], axis=1)
        keep = self.tail_len
        if om_c.shape[1] > keep:
            om_c, vz_c = om_c[:, -keep:], vz_c[:, -keep:]
        for i in np.flatnonzero(limit < k):
            # a run that ended (non-finite) keeps the tail up to its last valid sample
            if i not in self._frozen_tail:
                lim = max(int(limit[i]), 0)
                om_i = np.concatenate([self.tail_om[i], omega[i, :lim]])[-keep:]
                vz_i = np.concatenate([self.tail_vz[i], velocity_ned_z[i, :lim]])[-keep:]
                self._frozen_tail[i] = (om_i, vz_i)
        self.tail_om, self.tail_vz = om_c, vz_c
        self.count += k

    def _inverted(self, mask, idx):
        """Longest contiguous interval of ``mask`` (as :func:`_longest_run`), carried across chunks."""
        prev = np.concatenate([self.inv_prev[:, None], mask[:, :-1]], axis=1)
        starts = mask & ~prev
        cur = np.where(starts, idx[None, :], -1)
        cur[:, 0] = np.where(starts[:, 0], idx[0], np.where(mask[:, 0], self.inv_start, -1))
        run_start = np.maximum.accumulate(cur, axis=1)
        # an interval ends at sample i - 1 where mask[i - 1] and not mask[i] (i within this chunk)
        ri, ji = np.nonzero(prev & ~mask)
        if ri.size:
            start_of_end = np.where(ji > 0, run_start[ri, np.maximum(ji - 1, 0)], self.inv_start[ri])
            t = self.t_all
            step = t[1] - t[0] if self.n > 1 else 0.0
            length = t[idx[ji] - 1] - t[start_of_end] + step
            # per run the first longest interval of this chunk (np.nonzero is row-major, ji increasing)
            order = np.lexsort((ji, -length, ri))
            first = order[np.concatenate([[True], ri[order][1:] != ri[order][:-1]])]
            rr, ll = ri[first], length[first]
            better = ll > self.inv_best[rr]
            self.inv_best[rr[better]] = ll[better]
            self.inv_best_start[rr[better]] = start_of_end[first][better]
        self.inv_start = np.where(mask[:, -1], run_start[:, -1], -1)
        self.inv_prev = mask[:, -1].copy()

    def _close(self, i, start, end):
        t = self.t_all
        length = t[end] - t[start] + (t[1] - t[0] if self.n > 1 else 0.0)
        if length > self.inv_best[i]:
            self.inv_best[i], self.inv_best_start[i] = float(length), start

    def result(self) -> list[dict]:
        """Per-run summary dicts (keys of :func:`summarize`)."""
        out = []
        t = self.t_all
        for i in range(self.runs):
            n_ok = self.n if self.n_ok[i] < 0 else int(self.n_ok[i])
            if i in self._frozen_tail:
                om_t, vz_t = self._frozen_tail[i]
            else:
                om_t, vz_t = self.tail_om[i], self.tail_vz[i]
            if self.inv_start[i] >= 0 and n_ok == self.n:
                self._close(i, self.inv_start[i], n_ok - 1)
                self.inv_start[i] = -1
            s: dict = {"gyro_range_deg_s": float(self.range_deg_s[i])}
            if n_ok == 0:
                s.update(
                    max_altitude_loss=None,
                    final_altitude_offset=None,
                    max_horizontal_deviation=None,
                    max_abs_rates=[None, None, None],
                    first_gyro_saturation_time=None,
                    gyro_saturated_time=None,
                    steady_spin_rate=None,
                )
            else:
                tt = t[:n_ok]
                tail_t = tt[n_ok - len(vz_t) :]
                last = tail_t >= tt[-1] - 1.0
                s["max_altitude_loss"] = float(self.max_dz[i])
                s["final_altitude_offset"] = float(-self.last_dz[i])
                s["max_horizontal_deviation"] = float(self.max_hor[i])
                s["max_abs_rates"] = self.max_rates[i].tolist()
                s["first_gyro_saturation_time"] = float(t[self.first_sat[i]]) if self.first_sat[i] >= 0 else None
                s["gyro_saturated_time"] = float(self.n_sat[i] * (tt[1] - tt[0])) if n_ok > 1 else 0.0
                s["steady_spin_rate"] = float(np.mean(np.linalg.norm(om_t[last], axis=1)))
            s["wls_not_converged_steps"] = int(self.n_notconv[i])
            reason = None
            if n_ok < self.n:
                reason = f"non-finite state from t = {t[n_ok]:.4f} s"
            elif s["max_altitude_loss"] > self.crit.max_altitude_loss_m:
                reason = (
                    f"altitude loss above {self.crit.max_altitude_loss_m:g} m (from t = {t[self.first_loss[i]]:.3f} s)"
                )
            elif self.inv_best[i] > self.crit.inverted_time_s:
                reason = (
                    f"thrust axis below the horizon for {self.inv_best[i]:.2f} s "
                    f"(from t = {t[self.inv_best_start[i]]:.3f} s)"
                )
            else:
                sink = float(np.mean(vz_t[last]))
                if sink > self.crit.sink_rate_mps:
                    reason = f"still sinking at {sink:.2f} m/s over the last second"
            s["lost"] = reason is not None
            s["lost_reason"] = reason
            s["criteria"] = asdict(self.crit)
            out.append(s)
        return out


def ned_z_components(q, v_b):
    """NED z-components of the velocity and of the thrust axis ``-z_b`` from ``q_bg`` and ``V_Kb``.

    Parameters
    ----------
    q : (..., 4) q_bg, scalar first (normalised here, as in :func:`relaxhover.frames.dcm_from_quat_np`)
    v_b : (..., 3) m/s, FRD

    Returns
    -------
    vz : (...,) m/s, NED z of ``M_bg^T V_Kb`` (positive down)
    axis_z : (...,) NED z of the thrust axis (negative: pointing up)
    """
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    q0, q1, q2, q3 = np.moveaxis(q, -1, 0)
    # third column of M_bg, the same expressions as dcm_from_quat_np
    m02 = 2 * (q1 * q3 - q0 * q2)
    m12 = 2 * (q2 * q3 + q0 * q1)
    m22 = q0**2 - q1**2 - q2**2 + q3**2
    v_b = np.asarray(v_b, dtype=float)
    vz = m02 * v_b[..., 0] + m12 * v_b[..., 1] + m22 * v_b[..., 2]
    return vz, -m22


#: Entries of the running-metric state accumulated inside the closed-loop Function (see
#: :func:`relaxhover.loop.build_loop_step` with ``records="metrics"``): times in s, -1 = not yet.
METRIC_STATE = (
    "ok",  # 1 while every sample so far is finite
    "n_ok",  # finite samples
    "max_dz",  # m, max of z - z0 (NED, positive = below the start)
    "last_dz",  # m, z - z0 of the last finite sample
    "first_loss_t",  # s, first sample with z - z0 above the altitude-loss limit
    "max_hor",  # m, max horizontal distance from the start
    "max_p",
    "max_q",
    "max_r",  # rad/s, max |p|, |q|, |r|
    "first_sat_t",  # s, first sample with a rate beyond the gyro range
    "n_sat",  # samples beyond the gyro range
    "n_notconv",  # samples with a non-converged allocation
    "inv_start_t",  # s, start of the open thrust-axis-below-horizon interval
    "inv_last_t",  # s, last sample of that interval so far
    "inv_best_len",  # s, longest closed interval
    "inv_best_start",  # s, its start
    "win_sum_norm",  # sum of ||Omega|| over the last-second window
    "win_n",  # samples in the window
    "win_sum_vz",  # m/s, sum of the NED z velocity over the window
    "z0",
    "x0",
    "y0",  # m, start position
    "sat_threshold",  # rad/s, gyro range
    "loss_limit",  # m, altitude-loss limit of the criteria
    "window_start",  # s, first instant of the last-second window
)


def metric_state0(x0_position, n_samples, ts, gyro_range_deg_s=2000.0, criteria=None) -> np.ndarray:
    """Return the initial running-metric state (:data:`METRIC_STATE`) of a run starting at ``x0_position``.

    ``x0_position`` is the NED start position (m); the window of the last second starts at
    ``(n_samples - 1) ts - 1``.

    Parameters
    ----------
    x0_position : (3,) array
        Start position, NED, m.
    n_samples : int
        Number of samples of the run (``t_k = k ts``).
    ts : float
        Sample interval, s.
    gyro_range_deg_s : float, default 2000
        Gyro measurement range, deg/s (the saturation threshold).
    criteria : LossCriteria, optional
        Thresholds of the lost criterion (default :class:`LossCriteria`).

    Returns
    -------
    ndarray, (len(METRIC_STATE),)
        The running-metric state before the first sample.
    """
    crit = criteria or LossCriteria()
    t_last = (int(n_samples) - 1) * float(ts)
    vals = dict.fromkeys(METRIC_STATE, 0.0)
    vals.update(ok=1.0, max_dz=-1e300, max_hor=-1e300, max_p=-1e300, max_q=-1e300, max_r=-1e300)
    vals.update(first_loss_t=-1.0, first_sat_t=-1.0, inv_start_t=-1.0, inv_last_t=-1.0, inv_best_start=-1.0)
    vals.update(z0=x0_position[2], x0=x0_position[0], y0=x0_position[1])
    vals.update(sat_threshold=float(np.deg2rad(gyro_range_deg_s)), loss_limit=crit.max_altitude_loss_m)
    vals.update(window_start=t_last - 1.0)
    return np.array([vals[k] for k in METRIC_STATE])


def summary_from_metric_state(state, n_samples, ts, gyro_range_deg_s=2000.0, criteria=None) -> dict:
    """Return the :func:`summarize` dict of a final running-metric state.

    Maxima, counts, first times and the inverted interval are exact; the last-second means are running
    sums (equal to :func:`summarize` to rounding). A run with a non-finite state reports no steady spin
    rate (the window of its last finite second is not tracked); its reason is the non-finite state.

    Parameters
    ----------
    state : (len(METRIC_STATE),) array
        Running-metric state after the last sample (:func:`relaxhover.loop.metric_update`).
    n_samples : int
        Number of samples of the run.
    ts : float
        Sample interval, s.
    gyro_range_deg_s : float, default 2000
        Gyro measurement range, deg/s (reported; the threshold itself is in ``state``).
    criteria : LossCriteria, optional
        Thresholds of the lost criterion (default :class:`LossCriteria`; the altitude-loss limit itself is
        in ``state``).

    Returns
    -------
    dict
        The keys of :func:`summarize`.
    """
    crit = criteria or LossCriteria()
    m = dict(zip(METRIC_STATE, np.asarray(state, dtype=float), strict=True))
    n = int(n_samples)
    t = np.arange(n) * float(ts)
    n_ok = int(m["n_ok"])
    best, best_start = m["inv_best_len"], m["inv_best_start"]
    if m["inv_start_t"] >= 0:  # close the interval open at the end of the finite part
        length = m["inv_last_t"] - m["inv_start_t"] + (t[1] - t[0] if n > 1 else 0.0)
        if length > best:
            best, best_start = length, m["inv_start_t"]
    out: dict = {"gyro_range_deg_s": float(gyro_range_deg_s)}
    if n_ok == 0:
        out.update(no_finite_sample())
    else:
        out["max_altitude_loss"] = float(m["max_dz"])
        out["final_altitude_offset"] = float(-m["last_dz"])
        out["max_horizontal_deviation"] = float(m["max_hor"])
        out["max_abs_rates"] = [float(m["max_p"]), float(m["max_q"]), float(m["max_r"])]
        out["first_gyro_saturation_time"] = float(m["first_sat_t"]) if m["first_sat_t"] >= 0 else None
        out["gyro_saturated_time"] = float(m["n_sat"] * (t[1] - t[0])) if n_ok > 1 else 0.0
        full = n_ok == n and m["win_n"] > 0
        out["steady_spin_rate"] = float(m["win_sum_norm"] / m["win_n"]) if full else None
    out["wls_not_converged_steps"] = int(m["n_notconv"])
    reason = None
    if n_ok < n:
        reason = f"non-finite state from t = {t[n_ok]:.4f} s"
    elif out["max_altitude_loss"] > crit.max_altitude_loss_m:
        reason = f"altitude loss above {crit.max_altitude_loss_m:g} m (from t = {m['first_loss_t']:.3f} s)"
    elif best > crit.inverted_time_s:
        reason = f"thrust axis below the horizon for {best:.2f} s (from t = {best_start:.3f} s)"
    else:
        sink = float(m["win_sum_vz"] / m["win_n"]) if m["win_n"] > 0 else 0.0
        if sink > crit.sink_rate_mps:
            reason = f"still sinking at {sink:.2f} m/s over the last second"
    out["lost"] = reason is not None
    out["lost_reason"] = reason
    out["criteria"] = asdict(crit)
    return out
