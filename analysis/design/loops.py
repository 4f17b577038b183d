"""Loop metrics of the discrete inner INDI loop at Ts = 2.5 ms: margins, bandwidth, poles, step, sweeps.

On the single-channel model of :mod:`analysis.design.loop_model` (linearised about the healthy hover, normalised
units, docs/model.md §M14-§M24). Margins are those of the loop broken at the plant input (the duty
command), computed by ``control.stability_margins`` (:func:`margins_control`) and independently by root
finding on the frequency response (:func:`margins_bisect`). :func:`loop_report` collects margins,
bandwidth, closed-loop poles and step metrics of one channel; :func:`margins_vs_lag` and
:func:`margins_vs_sensor_filter` sweep them; :func:`with_discrete_margins` adds them to a gain design of
:mod:`analysis.design.gains`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import control
import numpy as np
import scipy.optimize

from analysis.design.gains import LEAN_TABLE2, YAW_TABLE2, GainDesign, lqr_gains
from analysis.design.loop_model import LoopConfig, closed_loop, loop_transfer, step_output

__all__ = [
    "LoopReport",
    "margins_bisect",
    "margins_control",
    "bandwidth",
    "loop_report",
    "feedback_poles",
    "margins_vs_lag",
    "margins_vs_sensor_filter",
    "with_discrete_margins",
    "frequency_response",
]


def frequency_response(sys, w):
    """Evaluate the first input -> first output response of a discrete state-space system on the unit circle.

    Parameters
    ----------
    sys : control.StateSpace
        Discrete system (sample time ``sys.dt``, s).
    w : float or array_like
        Frequencies, rad/s (``z = exp(j w dt)``).

    Returns
    -------
    numpy.ndarray of complex
        ``C (z I - A)^-1 B + D`` per frequency.
    """
    ts = sys.dt
    z = np.exp(1j * np.asarray(w) * ts)
    a, b, c, d = sys.A, sys.B, sys.C, sys.D
    n = a.shape[0]
    z = np.atleast_1d(z)
    m = z[:, None, None] * np.eye(n)[None] - a[None]
    x = np.linalg.solve(m, np.broadcast_to(b[:, :1], (z.size, n, 1)))
    return (c[:1] @ x)[:, 0, 0] + d[0, 0]


def _classify(gms_inv, pms):
    """Upper/lower gain margins and the phase margin from crossover values (see :func:`margins_bisect`)."""
    up = [g for g in gms_inv if g > 1.0]
    lo = [g for g in gms_inv if g < 1.0]
    pm = min(pms, key=abs) if pms else math.inf
    return (min(up) if up else math.inf), (max(lo) if lo else 0.0), pm


def margins_bisect(loop: control.StateSpace, n_grid: int = 1500) -> dict:
    """Margins from the discrete frequency response by grid + Brent root finding.

    Independent of python-control's margin code. The inner INDI loop is of type 3 (plant double
    integrator, and the u0 path acts as an integrator of the increment), so it is conditionally
    stable and has two gain margins: ``gain_margin`` (upper, smallest ``1/|L| > 1`` at a phase
    crossover ``Im L = 0, Re L < 0``) and ``gain_margin_lower`` (largest ``1/|L| < 1``); the closed
    loop is stable for loop-gain factors between them. ``phase_margin_deg``: the smallest
    ``|180 deg + arg L|`` over the gain crossovers ``|L| = 1``. Grid up to Nyquist, log spaced.

    Parameters
    ----------
    loop : control.StateSpace
        Discrete SISO loop transfer (:func:`analysis.design.loop_model.loop_transfer`), sample time ``loop.dt``, s.
    n_grid : int
        Points of the log-spaced frequency grid from 0.01 rad/s to the Nyquist frequency ``pi/dt``.

    Returns
    -------
    dict
        ``gain_margin`` (upper, a factor on the loop gain; inf without a phase crossover above 1),
        ``gain_margin_lower`` (factor; 0 without one below 1), ``phase_margin_deg`` (deg; inf without a gain
        crossover), ``phase_crossover_rad_s`` and ``crossover_rad_s`` (rad/s of the crossovers that set the
        upper gain margin and the phase margin; NaN if none).
    """
    wn = math.pi / loop.dt
    w = np.geomspace(1e-2, wn * (1 - 1e-9), n_grid)
    resp = frequency_response(loop, w)

    def mag(x):
        return abs(frequency_response(loop, x)[0]) - 1.0

    def imag(x):
        return frequency_response(loop, x)[0].imag

    pcs, gcs = [], []
    im = resp.imag
    for i in np.nonzero(np.sign(im[:-1]) * np.sign(im[1:]) < 0)[0]:
        x = scipy.optimize.brentq(imag, w[i], w[i + 1], xtol=1e-12)
        val = frequency_response(loop, x)[0]
        if val.real < 0:
            pcs.append((1.0 / abs(val), x))
    mg = np.abs(resp) - 1.0
    for i in np.nonzero(np.sign(mg[:-1]) * np.sign(mg[1:]) < 0)[0]:
        x = scipy.optimize.brentq(mag, w[i], w[i + 1], xtol=1e-12)
        ph = math.degrees(np.angle(frequency_response(loop, x)[0]))
        marg = (ph + 180.0) % 360.0
        gcs.append((marg - 360.0 if marg > 180.0 else marg, x))
    nyq = frequency_response(loop, [wn])[0]  # z = -1: L is real there, a phase crossover if negative
    if nyq.real < 0:
        pcs.append((1.0 / abs(nyq), wn))
    gm_up, gm_lo, pm = _classify([g for g, _ in pcs], [p for p, _ in gcs])
    wpc = next((x for g, x in pcs if g == gm_up), math.nan)
    wgc = next((x for p, x in gcs if p == pm), math.nan)
    return {
        "gain_margin": gm_up,
        "gain_margin_lower": gm_lo,
        "phase_margin_deg": pm,
        "phase_crossover_rad_s": wpc,
        "crossover_rad_s": wgc,
    }


def margins_control(loop: control.StateSpace, n_grid: int = 1500) -> dict:
    """Compute the same margins with ``control.stability_margins(returnall=True)`` on frequency-response data.

    (python-control's polynomial method is ill-conditioned for this 20+-state loop with poles at
    z = 1, so its FRD method on a dense grid up to Nyquist is used.)

    Parameters
    ----------
    loop : control.StateSpace
        Discrete SISO loop transfer (:func:`analysis.design.loop_model.loop_transfer`), sample time ``loop.dt``, s.
    n_grid : int
        Points of the log-spaced frequency grid from 0.01 rad/s to the Nyquist frequency ``pi/dt``.

    Returns
    -------
    dict
        ``gain_margin`` (upper, a factor on the loop gain; inf without a phase crossover above 1),
        ``gain_margin_lower`` (factor; 0 without one below 1), ``phase_margin_deg`` (deg; inf without a gain
        crossover), ``phase_crossover_rad_s`` and ``crossover_rad_s`` (rad/s of the crossovers that set the
        upper gain margin and the phase margin; NaN if none).
    """
    w = np.geomspace(1e-2, math.pi / loop.dt * (1 - 1e-9), n_grid)
    frd = control.frd(frequency_response(loop, w), w)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(frd, returnall=True)
    gm, pm, wpc, wgc = (list(np.atleast_1d(v)) for v in (gm, pm, wpc, wgc))
    nyq = frequency_response(loop, [math.pi / loop.dt])[0]  # the data end at Nyquist, where L is real
    if nyq.real < 0:
        gm.append(1.0 / abs(nyq))
        wpc.append(math.pi / loop.dt)
    pm = [((p + 180.0) % 360.0) - 180.0 for p in pm]  # python-control reports 180 + arg L unwrapped
    gm_up, gm_lo, pmin = _classify(gm, pm)
    return {
        "gain_margin": gm_up,
        "gain_margin_lower": gm_lo,
        "phase_margin_deg": pmin,
        "phase_crossover_rad_s": float(wpc[gm.index(gm_up)]) if np.isfinite(gm_up) else math.nan,
        "crossover_rad_s": float(wgc[pm.index(pmin)]) if pm else math.nan,
    }


def bandwidth(sys: control.StateSpace, dbdrop: float = -3.0) -> float:
    """First frequency (rad/s) where |H| drops ``dbdrop`` dB below |H(0)| (discrete SISO), NaN if never.

    Parameters
    ----------
    sys : control.StateSpace
        Discrete system (sample time ``sys.dt``, s); its first input -> first output response is used.
    dbdrop : float
        Level relative to ``|H(0)|``, dB (negative; ``|H(0)|`` is evaluated at 1e-6 rad/s).

    Returns
    -------
    float
        Frequency, rad/s, found on a log grid from 0.01 rad/s to Nyquist and refined by root finding (0.01
        when ``|H|`` is already below the level there, NaN when it never drops below it).
    """
    wn = math.pi / sys.dt
    w = np.geomspace(1e-2, wn * (1 - 1e-9), 3000)
    h0 = abs(frequency_response(sys, [1e-6])[0])
    lvl = h0 * 10 ** (dbdrop / 20)
    mag = np.abs(frequency_response(sys, w)) - lvl
    idx = np.nonzero(mag < 0)[0]
    if idx.size == 0:
        return math.nan
    i = idx[0]
    if i == 0:
        return float(w[0])
    return float(scipy.optimize.brentq(lambda x: abs(frequency_response(sys, x)[0]) - lvl, w[i - 1], w[i], xtol=1e-10))


_REFERENCE_STATES = {"lean": ("ref_y", "ref_yd", "d0", "d0d", "d1", "d1d", "d2", "d2d"), "yaw": ("r_ref", "psi_ref")}


def feedback_poles(cfg: LoopConfig, sys: control.StateSpace) -> tuple[np.ndarray, np.ndarray]:
    """Split the closed-loop eigenvalues into feedback poles and reference-model poles.

    The reference model and delay states are driven by the command only (block-triangular A), so
    their poles (lean: ``1 - leanfreq Ts`` double, ``1 - 2 Ts/T_att`` double x3; yaw: ``1 - Ts/T_yaw``
    and the psi_ref integrator at 1) do not depend on the loop. Returns ``(feedback, reference)``,
    each sorted by decreasing modulus.

    Parameters
    ----------
    cfg : LoopConfig
        The loop; its channel names the reference-model and delay states.
    sys : control.StateSpace
        Discrete closed loop of :func:`analysis.design.loop_model.closed_loop` (its state labels).

    Returns
    -------
    feedback : complex ndarray
        z-plane poles of the feedback loop, by decreasing modulus.
    reference : complex ndarray
        z-plane poles of the reference models and delays, by decreasing modulus.

    Raises
    ------
    AssertionError
        If the reference states are driven by other states (A not block-triangular).
    """
    labels = list(sys.state_labels)
    ref = [labels.index(n) for n in _REFERENCE_STATES[cfg.channel]]
    rest = [i for i in range(len(labels)) if i not in ref]
    if np.max(np.abs(sys.A[np.ix_(ref, rest)])) != 0.0:
        raise AssertionError("reference states are not autonomous")
    fb = np.linalg.eigvals(sys.A[np.ix_(rest, rest)])
    rf = np.linalg.eigvals(sys.A[np.ix_(ref, ref)])
    return fb[np.argsort(-np.abs(fb))], rf[np.argsort(-np.abs(rf))]


@dataclass(frozen=True, eq=False)
class LoopReport:
    """Analysis of one channel's discrete loop (:func:`loop_report`).

    Attributes
    ----------
    channel : str
    gains : (3,) ndarray
    margins : dict
        From python-control (:func:`margins_control`): ``gain_margin`` (upper), ``gain_margin_lower``
        (the loop is conditionally stable), ``phase_margin_deg``, crossover frequencies (rad/s).
    margins_check : dict
        Same from :func:`margins_bisect` (independent root finding).
    bandwidth_rad_s : float
        -3 dB bandwidth of command -> output (lean: n_cmd -> y; yaw: r_cmd -> r).
    poles : ndarray
        Closed-loop feedback poles (z-plane), sorted by decreasing modulus.
    reference_poles : ndarray
        Poles of the reference models/delays (independent of the loop).
    spectral_radius : float
        max |feedback pole|; < 1 means the loop is stable.
    open_loop_unstable : int
        Poles of the loop transfer outside the unit circle. Non-zero (e.g. the controller's own
        u0/motor-model loop for omega_sf above ~650 rad/s) makes the classical margins meaningless.
    overshoot_pct, settling_time_s, rise_time_s : float
        ``control.step_info`` of the command step (2 % settling), NaN if unstable.
    """

    channel: str
    gains: np.ndarray
    margins: dict
    margins_check: dict
    bandwidth_rad_s: float
    poles: np.ndarray
    reference_poles: np.ndarray
    spectral_radius: float
    open_loop_unstable: int
    overshoot_pct: float
    settling_time_s: float
    rise_time_s: float

    @property
    def gain_margin_db(self) -> float:
        """Upper gain margin, dB."""
        return _db(self.margins["gain_margin"])

    @property
    def gain_margin_lower_db(self) -> float:
        """Lower gain margin (gain reduction to instability), dB."""
        return _db(self.margins["gain_margin_lower"])

    @property
    def phase_margin_deg(self) -> float:
        """Phase margin, deg."""
        return float(self.margins["phase_margin_deg"])

    def summary(self) -> dict:
        """Plain dict (JSON) of the scalar results."""
        return {
            "gain_margin_db": self.gain_margin_db,
            "gain_margin_lower_db": self.gain_margin_lower_db,
            "phase_margin_deg": self.phase_margin_deg,
            "crossover_rad_s": float(self.margins["crossover_rad_s"]),
            "phase_crossover_rad_s": float(self.margins["phase_crossover_rad_s"]),
            "bandwidth_rad_s": self.bandwidth_rad_s,
            "spectral_radius": self.spectral_radius,
            "open_loop_unstable_poles": self.open_loop_unstable,
            "overshoot_pct": self.overshoot_pct,
            "settling_time_s": self.settling_time_s,
            "rise_time_s": self.rise_time_s,
            "loop_broken_at": "plant input (duty command)",
        }


def _db(g):
    if g == 0:
        return -math.inf
    return 20.0 * math.log10(g) if np.isfinite(g) and g > 0 else math.inf


def loop_report(cfg: LoopConfig, gains=None, t_final: float = 2.0) -> LoopReport:
    """Margins, bandwidth, closed-loop poles and step metrics of one channel.

    Parameters
    ----------
    cfg : LoopConfig
        The loop (plant constants and controller constants).
    gains : array_like of 3, optional
        Feedback gains ``[k, k_dot, k_ddot]`` (default ``cfg.gains()``, the controller's).
    t_final : float
        Length of the command step response of the step metrics, s.

    Returns
    -------
    LoopReport
        Margins at the plant input, -3 dB bandwidth (rad/s), poles and step metrics (NaN when unstable).
    """
    gains = cfg.gains() if gains is None else np.asarray(gains, dtype=float)
    loop = loop_transfer(cfg, gains)
    cl = closed_loop(cfg, gains)
    poles, ref_poles = feedback_poles(cfg, cl)
    rad = float(np.max(np.abs(poles)))
    h = cl[step_output(cfg), 0]
    t = np.arange(0.0, t_final + 0.5 * cfg.ts, cfg.ts)
    # yaw: the psi_ref integrator (pole at z = 1) is cancelled in r_cmd -> r, whose final value is 1
    # (a ramp in psi is tracked with constant error by the type-2 loop); python-control's DC gain
    # of the unreduced realisation is not finite, so the final value is given.
    final = None if cfg.channel == "lean" else 1.0
    info = control.step_info(h, timepts=t, final_output=final) if rad < 1 else {}
    return LoopReport(
        channel=cfg.channel,
        gains=gains,
        margins={k: float(v) for k, v in margins_control(loop).items()},
        margins_check={k: float(v) for k, v in margins_bisect(loop).items()},
        bandwidth_rad_s=bandwidth(h) if rad < 1 else math.nan,
        poles=poles,
        reference_poles=ref_poles,
        spectral_radius=rad,
        open_loop_unstable=int(np.sum(np.abs(np.linalg.eigvals(loop.A)) > 1.0 + 1e-9)),
        overshoot_pct=float(info.get("Overshoot", math.nan)),
        settling_time_s=float(info.get("SettlingTime", math.nan)),
        rise_time_s=float(info.get("RiseTime", math.nan)),
    )


def margins_vs_lag(cfg: LoopConfig, lags, design=None) -> dict:
    """Redesign the channel's LQR gains for each T_h (fixed error limits) and analyse the loop.

    Returns arrays ``lag``, ``gains`` (N, 3), ``gain_margin_db``, ``phase_margin_deg``, ``spectral_radius``,
    ``bandwidth_rad_s``.

    Parameters
    ----------
    cfg : LoopConfig
        The loop (plant and controller constants); its gains are replaced by the redesigned ones.
    lags : array_like of float
        T_h of the designs, s (the loop model's own motor and filters are unchanged).
    design : ChainDesign, optional
        Error/input limits of the LQR design (default: the Table 2 inputs of the channel); its lag is replaced.

    Returns
    -------
    dict of ndarray
        One entry per lag: ``lag`` (s), ``gains`` (N, 3), ``gain_margin_db`` (dB), ``phase_margin_deg``
        (deg), ``spectral_radius``, ``open_loop_unstable`` (count) and ``bandwidth_rad_s`` (rad/s).
    """
    base = design or (LEAN_TABLE2 if cfg.channel == "lean" else YAW_TABLE2)
    rows = []
    for lag in np.asarray(lags, dtype=float):
        g = lqr_gains(base.with_lag(float(lag)))
        rows.append((g, loop_report(cfg, g)))
    return _sweep_table("lag", lags, rows)


def with_discrete_margins(design: GainDesign, vehicle=None) -> GainDesign:
    """Add the margins of the discrete loop to a gain design.

    Parameters
    ----------
    design : GainDesign
        Result of :func:`analysis.design.gains.design_gains`.
    vehicle : Vehicle, optional
        Plant constants of the loop model (:meth:`LoopConfig.from_vehicle`); default: the
        :class:`LoopConfig` defaults (``minnie`` at hover).

    Returns
    -------
    GainDesign
        A copy whose ``margins[channel]["discrete"]`` is the :meth:`LoopReport.summary` of the
        discrete loop at Ts with the design's gains and its reference model's controller constants.
    """
    params = design.reference_model.controller_params()
    margins = {ch: dict(m) for ch, m in design.margins.items()}
    for ch in margins:
        if vehicle is not None:
            cfg = LoopConfig.from_vehicle(vehicle, channel=ch, params=params)
        else:
            cfg = LoopConfig(channel=ch, params=params)
        margins[ch]["discrete"] = loop_report(cfg, getattr(design, ch)).summary()
    return dataclasses.replace(design, margins=margins)


def margins_vs_sensor_filter(cfg: LoopConfig, omegas, gains=None) -> dict:
    """Vary the sensor-filter frequency omega_sf (and with it T_att = T_mot + 2/omega_sf, as the controller does).

    Parameters
    ----------
    cfg : LoopConfig
        The loop; its ``params.omega_sens`` is replaced at every point.
    omegas : array_like of float
        Sensor-filter natural frequencies omega_sf, rad/s.
    gains : array_like of 3, optional
        Feedback gains ``[k, k_dot, k_ddot]`` at every point (default ``cfg.gains()``, the controller's).

    Returns
    -------
    dict of ndarray
        One entry per frequency: ``omega_sf`` (rad/s), ``gains`` (N, 3), ``gain_margin_db`` (dB),
        ``phase_margin_deg`` (deg), ``spectral_radius``, ``open_loop_unstable`` (count) and
        ``bandwidth_rad_s`` (rad/s).
    """
    rows = []
    for om in np.asarray(omegas, dtype=float):
        c = cfg.replace(omega_sens=float(om))
        g = c.gains() if gains is None else np.asarray(gains, dtype=float)
        rows.append((g, loop_report(c, g)))
    return _sweep_table("omega_sf", omegas, rows)


def _sweep_table(name, values, rows) -> dict:
    return {
        name: np.asarray(values, dtype=float),
        "gains": np.array([g for g, _ in rows]),
        "gain_margin_db": np.array([r.gain_margin_db for _, r in rows]),
        "phase_margin_deg": np.array([r.phase_margin_deg for _, r in rows]),
        "spectral_radius": np.array([r.spectral_radius for _, r in rows]),
        "open_loop_unstable": np.array([r.open_loop_unstable for _, r in rows]),
        "bandwidth_rad_s": np.array([r.bandwidth_rad_s for _, r in rows]),
    }
