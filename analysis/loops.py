"""Loop analysis of the discrete inner INDI loop at Ts = 2.5 ms (docs/model.md §M14-§M24, paper Figs. 3-5).

One channel at a time, linearised about the healthy hover (where the WLS allocation is an exact
inverse: its regularisation is ~1e-6 of the primary weight, docs/model.md §M22), in *normalised* units: the
true control effectiveness of the channel is 1, so ``u`` is the duty increment along the channel's
allocation direction and the plant's pseudo-control is ``nu = x_p + rho * x_p_dot``.

Plant (continuous, sampled with the controller's ZOH; exactly by ``expm`` or by Heun sub-steps as
the simulator integrates, :attr:`LoopConfig.plant_substeps`)::

    y_ddot = nu - c y_dot,     nu = x_p + rho x_p_dot,     x_p_dot = (u - x_p) / tau

``y`` is a body lean-vector component (``lean``, rad; ``y_ddot`` ~ -q_dot or +p_dot) or the yaw angle
(``yaw``, rad). ``tau`` is the motor's rotor-speed time constant linearised at hover (paper Eq. 7),
``rho = G_dt/G_red`` (s) is the rotor-inertia reaction torque relative to the drag torque (yaw only;
docs/model.md §M21 ``ny_du_dt``), ``c = Gamma/I`` the rotational damping (1/s).

Controller, step k, exactly the structure of docs/model.md §M14-§M21 and ``relaxhover.control`` (the filter
functions are the controller's own :func:`relaxhover.control.filters.pt2_step`/``pt1_step``):

1. sensor filters PT2(omega_sf, zeta_sf), forward Euler, on ``y`` (from M_bg) and ``y_dot`` (from
   Omega); ``y_f``, ``y_dot_f`` are filter states; ``y_ddot_f = (y_dot_f,k - y_dot_f,k-1)/Ts``;
2. lean: reference PT2(leanfreq, leandamp) on the command, its (y, y_dot, y_ddot) delayed by three
   PT2(2/T_att, 1); yaw: PT1(yawratetc) on the yaw-rate command, psi_ref = sum Ts r_ref, no delay;
3. ``Delta nu = y_ddot_ref(undelayed) - y_ddot_f + k e + k_dot e_dot + k_ddot e_ddot``;
4. allocation ``G1 Delta u_k = Delta nu + G2 Delta u_{k-1}``, ``G1 = mu + rho/Ts``, ``G2 = rho/Ts``
   (``mu``: model/true effectiveness ratio, 1 when the model matches);
5. ``u_k = Delta u_k + u_bar_k``; motor model ``x_ref`` PT1(T_mot) on ``u_k``; ``u_bar`` = x_ref delayed
   one sample, then PT2(omega_sf, zeta_sf).

Margins are those of the loop broken at the plant input (the duty command), computed by
``control.stability_margins`` and independently by root finding on the frequency response
(:func:`margins_bisect`). The saturations and the lateral coupling terms (``ny_du_dt`` roll/pitch
entries, I_xz) are not part of this single-channel linear model.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import control
import numpy as np
import scipy.linalg
import scipy.optimize

from relaxhover.control.filters import pt1_step, pt2_step
from relaxhover.control.params import ControllerParams
from relaxhover.errors import InputError

from .gains import LEAN_TABLE2, YAW_TABLE2, GainDesign, lqr_gains

__all__ = [
    "CHANNELS",
    "LoopConfig",
    "LoopReport",
    "plant_model",
    "controller_model",
    "loop_transfer",
    "closed_loop",
    "margins_bisect",
    "margins_control",
    "bandwidth",
    "loop_report",
    "feedback_poles",
    "margins_vs_lag",
    "margins_vs_sensor_filter",
    "with_discrete_margins",
    "frequency_response",
    "step_output",
]

CHANNELS = ("lean", "yaw")


@dataclass(frozen=True)
class LoopConfig:
    """Single-channel loop model (module docstring).

    Attributes
    ----------
    channel : {"lean", "yaw"}
    params : ControllerParams
        Controller constants (Ts, T_mot, sensor filter, reference models); the feedback gains are
        passed separately to the functions so that they can be redesigned.
    tau : float
        Plant motor time constant, s (default: ``minnie`` at hover, 22.0 ms, see :meth:`from_vehicle`).
    rho : float
        Rotor-inertia reaction relative to drag-torque effectiveness, s (0 for lean).
    damping_rate : float
        Gamma/I of the channel's axis, 1/s.
    mu : float
        Controller effectiveness / true effectiveness (1 = matched).
    plant_substeps : int or None
        None: exact ZOH discretisation; n: n Heun steps per Ts (the simulator's 1200 Hz = 3).
    """

    channel: str = "lean"
    params: ControllerParams = field(default_factory=ControllerParams)
    tau: float = 0.02197
    rho: float = 0.0
    damping_rate: float = 0.0
    mu: float = 1.0
    plant_substeps: int | None = None

    def __post_init__(self):
        """Validate the channel and the plant constants."""
        if self.channel not in CHANNELS:
            raise InputError(f"channel must be one of {', '.join(CHANNELS)}, got {self.channel!r}")
        for name in ("tau", "mu"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be positive, got {v!r}")
        if not (math.isfinite(self.rho) and self.rho >= 0 and math.isfinite(self.damping_rate)):
            raise InputError("rho must be >= 0 and damping_rate finite")
        if self.plant_substeps is not None and int(self.plant_substeps) < 1:
            raise InputError(f"plant_substeps must be None or >= 1, got {self.plant_substeps!r}")

    @property
    def ts(self) -> float:
        """Controller sample time Ts, s."""
        return self.params.ts

    def gains(self) -> np.ndarray:
        """Return the controller's own gains of this channel [k, k_dot, k_ddot]."""
        p = self.params
        return np.array([p.k_n, p.k_nd, p.k_ndd] if self.channel == "lean" else [p.k_psi, p.k_r, p.k_rd])

    def replace(self, **kw) -> LoopConfig:
        """Copy with fields replaced; ``omega_sens=...`` etc. are forwarded to ``params``."""
        pkw = {k: kw.pop(k) for k in list(kw) if k in {f.name for f in dataclasses.fields(ControllerParams)}}
        params = dataclasses.replace(self.params, **pkw) if pkw else self.params
        return dataclasses.replace(self, params=params, **kw)

    @classmethod
    def from_vehicle(cls, vehicle, channel="lean", params: ControllerParams | None = None, axis=None, **kw):
        """Plant constants of ``vehicle`` at its healthy hover.

        ``tau = J/(K_T^2/R + 2 d w_h)`` (paper Eq. 7 linearised), ``c = Gamma/I`` on the roll axis
        (lean, ``axis="pitch"`` for the other component) or yaw axis, and for yaw
        ``rho = sum_i |G_dt,i| / sum_i |G_red,i|`` along the yaw allocation direction (spin pattern):
        ``G_red,i ∝ 2 d w_h D`` (drag torque), ``G_dt,i ∝ J D`` (reaction torque), D = dw/du.
        """
        from relaxhover.trim import hover_trim

        if channel not in CHANNELS:
            raise InputError(f"channel must be one of {', '.join(CHANNELS)}, got {channel!r}")
        m, r = vehicle.motor, vehicle.rotors
        w_h = hover_trim(vehicle).rotor_speed
        kt2r = m.torque_constant**2 / m.resistance
        tau = float(np.mean(r.inertia / (kt2r + 2.0 * r.drag_coefficient * w_h)))
        ii = np.linalg.inv(vehicle.inertia)
        if channel == "yaw":
            ax = 2
            rho = float(np.sum(r.inertia) / np.sum(2.0 * r.drag_coefficient * w_h))
        else:
            ax = 1 if axis == "pitch" else 0
            rho = 0.0
        damping_rate = float(vehicle.rotational_damping[ax] * ii[ax, ax])
        return cls(
            channel=channel, params=params or ControllerParams(), tau=tau, rho=rho, damping_rate=damping_rate, **kw
        )


# ---------------------------------------------------------------------------------------------- models
def _linear_map(fun, nx, nu):
    """Matrices of a linear map ``(x, u) -> (x_next, y)`` by evaluation on unit vectors (exact)."""
    x0, u0 = np.zeros(nx), np.zeros(nu)
    xn0, y0 = fun(x0, u0)
    if np.max(np.abs(xn0)) > 0 or np.max(np.abs(y0)) > 0:
        raise AssertionError("map is not linear (non-zero response at zero)")
    cols_a, cols_c = [], []
    for i in range(nx):
        e = np.zeros(nx)
        e[i] = 1.0
        xn, y = fun(e, u0)
        cols_a.append(xn)
        cols_c.append(y)
    cols_b, cols_d = [], []
    for j in range(nu):
        e = np.zeros(nu)
        e[j] = 1.0
        xn, y = fun(x0, e)
        cols_b.append(xn)
        cols_d.append(y)
    return (
        np.array(cols_a).T,
        np.array(cols_b).T.reshape(nx, nu),
        np.array(cols_c).T.reshape(-1, nx),
        np.array(cols_d).T.reshape(-1, nu),
    )


def plant_model(cfg: LoopConfig) -> control.StateSpace:
    """Discrete plant ``[y, y_dot, x_p]``, inputs ``[u, d]`` (``d``: disturbance on nu), outputs ``[y, y_dot, nu]``."""
    tau, rho, c = cfg.tau, cfg.rho, cfg.damping_rate
    a = np.array([[0.0, 1.0, 0.0], [0.0, -c, 1.0 - rho / tau], [0.0, 0.0, -1.0 / tau]])
    b = np.array([[0.0, 0.0], [rho / tau, 1.0], [1.0 / tau, 0.0]])
    ts = cfg.ts
    if cfg.plant_substeps is None:
        big = scipy.linalg.expm(np.block([[a, b], [np.zeros((2, 5))]]) * ts)
        ad, bd = big[:3, :3], big[:3, 3:]
    else:
        h = ts / int(cfg.plant_substeps)
        step = np.eye(3) + h * a + 0.5 * h**2 * a @ a  # Heun = 2nd-order Taylor for a linear ODE
        gam = (h * np.eye(3) + 0.5 * h**2 * a) @ b
        ad, bd = np.eye(3), np.zeros((3, 2))
        for _ in range(int(cfg.plant_substeps)):
            ad, bd = step @ ad, step @ bd + gam
    cc = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0 - rho / tau]])
    dc = np.array([[0.0, 0.0], [0.0, 0.0], [rho / tau, 0.0]])
    return control.ss(
        ad,
        bd,
        cc,
        dc,
        dt=ts,
        states=["y", "y_dot", "x_p"],
        inputs=["u", "d"],
        outputs=["y", "y_dot", "nu"],
        name="plant",
    )


_LEAN_STATES = [
    "fy",
    "fyd",
    "gy",
    "gyd",
    "rate_prev",
    "ref_y",
    "ref_yd",
    "d0",
    "d0d",
    "d1",
    "d1d",
    "d2",
    "d2d",
    "x_ref",
    "u0_delay",
    "u0_y",
    "u0_yd",
    "du_prev",
]
_YAW_STATES = [
    "fy",
    "fyd",
    "gy",
    "gyd",
    "rate_prev",
    "r_ref",
    "psi_ref",
    "x_ref",
    "u0_delay",
    "u0_y",
    "u0_yd",
    "du_prev",
]


def controller_model(cfg: LoopConfig, gains=None) -> control.StateSpace:
    """Discrete controller of one channel: inputs ``[r, y, y_dot]`` (sampled plant), output ``u``.

    ``r`` is the lean command n_cmd (lean) or the yaw-rate command r_cmd (yaw, rad/s). States are
    named after the controller's (see ``_LEAN_STATES``/``_YAW_STATES``).
    """
    p = cfg.params
    ts, wsf, zsf = p.ts, p.omega_sens, p.zeta_sens
    k1, k2, k3 = cfg.gains() if gains is None else np.asarray(gains, dtype=float)
    g2 = cfg.rho / ts
    g1 = cfg.mu + g2
    names = _LEAN_STATES if cfg.channel == "lean" else _YAW_STATES
    idx = {n: i for i, n in enumerate(names)}

    def step(x, inp):
        s = {n: x[i] for n, i in idx.items()}
        r, y, yd = inp
        nxt = dict(s)
        # 1. sensor filters (outputs = states, no feedthrough) and backward difference
        y_f, yd_f = s["fy"], s["gy"]
        ydd_f = (yd_f - s["rate_prev"]) / ts
        _, nxt["fy"], nxt["fyd"] = pt2_step(s["fy"], s["fyd"], y, wsf, zsf, ts)
        _, nxt["gy"], nxt["gyd"] = pt2_step(s["gy"], s["gyd"], yd, wsf, zsf, ts)
        nxt["rate_prev"] = yd_f
        # 2./3. references and pseudo-control increment
        if cfg.channel == "lean":
            ref_ydd, nxt["ref_y"], nxt["ref_yd"] = pt2_step(s["ref_y"], s["ref_yd"], r, p.leanfreq, p.leandamp, ts)
            wd = 2.0 / p.t_att
            for name, inval in (("d0", s["ref_y"]), ("d1", s["ref_yd"]), ("d2", ref_ydd)):
                _, nxt[name], nxt[name + "d"] = pt2_step(s[name], s[name + "d"], inval, wd, 1.0, ts)
            e, ed, edd = s["d0"] - y_f, s["d1"] - yd_f, s["d2"] - ydd_f
            dnu = (ref_ydd - ydd_f) + k1 * e + k2 * ed + k3 * edd
        else:
            rd_ref, nxt["r_ref"] = pt1_step(s["r_ref"], r, p.yawratetc, ts)
            nxt["psi_ref"] = s["psi_ref"] + ts * s["r_ref"]
            e, ed, edd = s["psi_ref"] - y_f, s["r_ref"] - yd_f, rd_ref - ydd_f
            dnu = rd_ref + k1 * e + k2 * ed + k3 * edd - ydd_f
        # 4. allocation with the G2 term; 5. command, motor model, u0 path
        du = (dnu + g2 * s["du_prev"]) / g1
        u = du + s["u0_y"]
        nxt["du_prev"] = du
        nxt["x_ref"] = s["x_ref"] + (ts / p.t_mot) * (u - s["x_ref"])
        _, nxt["u0_y"], nxt["u0_yd"] = pt2_step(s["u0_y"], s["u0_yd"], s["u0_delay"], wsf, zsf, ts)
        nxt["u0_delay"] = s["x_ref"]
        return np.array([nxt[n] for n in names]), np.array([u])

    a, b, c, d = _linear_map(step, len(names), 3)
    return control.ss(
        a, b, c, d, dt=ts, states=list(names), inputs=["r", "y", "y_dot"], outputs=["u"], name="controller"
    )


def closed_loop(cfg: LoopConfig, gains=None, loop_gain: float = 1.0) -> control.StateSpace:
    """Build the closed loop, inputs ``[r, d]``, outputs ``[y, y_dot, u, nu]``.

    ``loop_gain`` multiplies the duty command on its way to the plant (the controller's motor model
    still sees the unscaled command): at ``loop_gain`` = gain margin the loop is marginally stable.
    """
    pl, co = plant_model(cfg), controller_model(cfg, gains)
    ap, cp, dp = pl.A, pl.C, pl.D
    bu, bd = pl.B[:, :1], pl.B[:, 1:]
    ac, cc = co.A, co.C
    bcr, bcy = co.B[:, :1], co.B[:, 1:]
    dcr, dcy = co.D[:, :1], co.D[:, 1:]
    cy = cp[:2]  # y, y_dot: no feedthrough from the plant inputs
    k = float(loop_gain)
    nco = ac.shape[0]
    a = np.block([[ap + k * bu @ dcy @ cy, k * bu @ cc], [bcy @ cy, ac]])
    b = np.block([[k * bu @ dcr, bd], [bcr, np.zeros((nco, 1))]])
    u_row = np.hstack([dcy @ cy, cc])
    c = np.vstack(
        [np.hstack([cy, np.zeros((2, nco))]), u_row, np.hstack([cp[2:3], np.zeros((1, nco))]) + k * dp[2:3, :1] @ u_row]
    )
    d = np.zeros((4, 2))
    d[2, 0] = dcr[0, 0]
    d[3, 0] = k * dp[2, 0] * dcr[0, 0]
    d[3, 1] = dp[2, 1]
    return control.ss(
        a,
        b,
        c,
        d,
        dt=cfg.ts,
        states=list(pl.state_labels) + list(co.state_labels),
        inputs=["r", "d"],
        outputs=["y", "y_dot", "u", "nu"],
        name="closed_loop",
    )


def loop_transfer(cfg: LoopConfig, gains=None) -> control.StateSpace:
    """Loop transfer at the plant input, ``L = -C_y P_u`` (negative-feedback convention, SISO)."""
    pl, co = plant_model(cfg), controller_model(cfg, gains)
    p_u = pl[0:2, 0]
    c_y = co[0, 1:3]
    return -control.series(p_u, c_y)


# ---------------------------------------------------------------------------------------------- metrics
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
    """First frequency (rad/s) where |H| drops ``dbdrop`` dB below |H(0)| (discrete SISO), NaN if never."""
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


def step_output(cfg) -> int:
    """Return the output of :func:`closed_loop` whose command step is analysed: 0 (y) for lean, 1 (r) for yaw.

    Parameters
    ----------
    cfg : LoopConfig
        The loop (its ``channel``).

    Returns
    -------
    int
        Output index (lean: y; yaw: r = y_dot).
    """
    return 0 if cfg.channel == "lean" else 1


def loop_report(cfg: LoopConfig, gains=None, t_final: float = 2.0) -> LoopReport:
    """Margins, bandwidth, closed-loop poles and step metrics of one channel."""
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
        Result of :func:`analysis.gains.design_gains`.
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
    """Vary the sensor-filter frequency omega_sf (and with it T_att = T_mot + 2/omega_sf, as the controller does)."""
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
