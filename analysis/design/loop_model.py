"""Single-channel model of the discrete inner INDI loop at Ts = 2.5 ms (docs/model.md §M14-§M24, paper Figs. 3-5).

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

The saturations and the lateral coupling terms (``ny_du_dt`` roll/pitch entries, I_xz) are not part of
this single-channel linear model. Its margins, bandwidth, poles and step metrics are in
:mod:`analysis.design.loops`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import control
import numpy as np
import scipy.linalg

from relaxhover.control.filters import pt1_step, pt2_step
from relaxhover.control.params import ControllerParams
from relaxhover.errors import InputError

__all__ = [
    "CHANNELS",
    "LoopConfig",
    "plant_model",
    "controller_model",
    "closed_loop",
    "loop_transfer",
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

        Parameters
        ----------
        vehicle : relaxhover.vehicle.Vehicle
            Its motor (``torque_constant`` N m/A, ``resistance`` ohm), rotors (``inertia`` kg m^2,
            ``drag_coefficient`` N m/(rad/s)^2), inertia tensor (kg m^2, FRD body axes) and rotational damping
            (N m s/rad), at the healthy hover trim.
        channel : {"lean", "yaw"}
            Channel of the loop.
        params : ControllerParams, optional
            Controller constants (default :class:`ControllerParams`).
        axis : {None, "pitch"}
            Lean only: body axis whose damping rate is used, roll (FRD x, default) or ``"pitch"`` (FRD y);
            ignored for yaw (FRD z).
        **kw
            Further :class:`LoopConfig` fields (``mu``, ``plant_substeps``).

        Returns
        -------
        LoopConfig
            The loop with ``tau`` (s), ``rho`` (s) and ``damping_rate`` (1/s) of the vehicle.

        Raises
        ------
        InputError
            If ``channel`` is not one of :data:`CHANNELS`.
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

    Parameters
    ----------
    cfg : LoopConfig
        The loop: channel, controller constants (``params``) and the effectiveness ratio ``mu``, ``rho`` (s).
    gains : array_like of 3, optional
        Feedback gains ``[k, k_dot, k_ddot]`` (default ``cfg.gains()``, the controller's).

    Returns
    -------
    control.StateSpace
        Discrete (``dt`` = Ts, s) and exact: the controller step is linear and its matrices are read off it.
        Inputs ``r``, ``y`` (rad), ``y_dot`` (rad/s); output ``u``, the normalised duty command.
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

    Parameters
    ----------
    cfg : LoopConfig
        The loop (plant constants and controller constants).
    gains : array_like of 3, optional
        Feedback gains ``[k, k_dot, k_ddot]`` (default ``cfg.gains()``, the controller's).
    loop_gain : float
        Factor on the duty command between controller and plant (1: the nominal loop).

    Returns
    -------
    control.StateSpace
        Discrete (``dt`` = Ts, s); inputs ``r`` (command) and ``d`` (disturbance on nu, rad/s^2); outputs
        ``y`` (rad), ``y_dot`` (rad/s), ``u`` (normalised duty command) and ``nu`` (rad/s^2); states: those of
        :func:`plant_model`, then those of :func:`controller_model`.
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
    """Loop transfer at the plant input, ``L = -C_y P_u`` (negative-feedback convention, SISO).

    Parameters
    ----------
    cfg : LoopConfig
        The loop (plant constants and controller constants).
    gains : array_like of 3, optional
        Feedback gains ``[k, k_dot, k_ddot]`` (default ``cfg.gains()``, the controller's).

    Returns
    -------
    control.StateSpace
        Discrete SISO system (``dt`` = Ts, s) from the duty command at the plant input back to it, through the
        plant's ``y``, ``y_dot`` and the controller (command ``r`` = 0).
    """
    pl, co = plant_model(cfg), controller_model(cfg, gains)
    p_u = pl[0:2, 0]
    c_y = co[0, 1:3]
    return -control.series(p_u, c_y)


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
