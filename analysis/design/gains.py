"""Feedback-gain and reference-model design of the passive INDI controller (paper section 3.2, docs/model.md §M25).

The design plant is the *ideally inverted* loop of one channel (paper Fig. 4): after INDI the
controlled variable ``y`` (a lean-vector component, the yaw angle or a NED position) is a chain of
two integrators whose input ``nu`` acts through a first-order lag ``T_h`` that lumps the neglected
actuator and sensor-filter dynamics. With the error ``e = y_ref - y`` and ``x = [e, e_dot, e_ddot]``::

    x_dot = A x + B w,   A = [[0, 1, 0], [0, 0, 1], [0, 0, -1/T_h]],   B = [0, 0, 1/T_h]^T,
    w = -Delta_nu_ctrl = -K x,   Delta_nu_ctrl = k e + k_dot e_dot + k_ddot e_ddot   (paper Eq. 23)

so the closed-loop characteristic polynomial is::

    s^3 + (1 + k_ddot)/T_h s^2 + k_dot/T_h s + k/T_h.

LQR (LADAC ``ndiFeedbackGainLqr``, docs/model.md §M25): ``Q = diag(1/e_max^2)``, ``R = 1/nu_max^2``,
``K = R^-1 B^T P`` from the continuous algebraic Riccati equation. Only the ratios
``e_max/nu_max`` matter; with ``nu_max = 1`` the error limits are in units of the channel
(rad or m) per unit pseudo-control (rad/s^2 or m/s^2). Defaults reproduce paper Table 2:

* lean: ``T_h = 0.032 s``, ``e_max/nu_max = [0.005, 0.035, 2]`` -> ``K = [200, 39.9604, 0.9513]``;
* yaw:  ``T_h = 0.032 s``, ``e_max/nu_max = [0.02, 0.1, 4]``   -> ``K = [50, 15.6068, 0.4357]``.

``T_h = 0.032 s`` is ``T_mot + 2/omega_sf`` with the controller's motor time constant 0.028 s and
the sensor filter rounded to 500 rad/s. :func:`derived_lag` computes the same quantity from the
controller parameters actually used (0.031979 s for ``minnie``); a design on the derived lag is
offered (``lag="derived"``) but the default keeps 0.032 s so that Table 2 is reproduced.

Position gains (paper Table 2, docs/model.md §M16) are **tabulated, not designed**: no round set of LQR
design inputs reproduces them (docs/model.md §M25); they are returned as given and labelled so.

Reference models (docs/model.md §M18): lean PT2(omega_n = 15 rad/s, zeta = 1), vertical PT2(15, 1),
yaw-rate PT1(0.1 s); the lean reference and its two derivatives are delayed by PT2 filters
with ``omega = 2/T_att``, ``zeta = 1`` (group delay ``T_att = T_mot + 2/omega_sf``, the lag the
feedback signals suffer), and the position reference by PT2(``2/T_inner``, 1) with
``T_inner = 2/omega_n + T_att``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import control
import numpy as np
import scipy.linalg

from relaxhover.control.params import ControllerParams
from relaxhover.errors import InputError

__all__ = [
    "ChainDesign",
    "ReferenceModelDesign",
    "GainDesign",
    "LEAN_TABLE2",
    "YAW_TABLE2",
    "POSITION_TABLE2",
    "TABLE2_GAINS",
    "CONTROLLER_T_MOT",
    "CONTROLLER_OMEGA_SF",
    "chain_plant",
    "lqr_gains",
    "place_gains",
    "characteristic_polynomial",
    "closed_loop_poles",
    "chain_margins",
    "derived_lag",
    "motor_time_constants",
    "default_place_poles",
    "design_gains",
]

_CP = ControllerParams()
#: Controller motor-model time constant T_mot, s (docs/model.md §M20; the code's value, not R J / K_T^2).
CONTROLLER_T_MOT = _CP.t_mot
#: Controller sensor-filter natural frequency omega_sf = 80 * 2 pi rad/s (docs/model.md §M15).
CONTROLLER_OMEGA_SF = _CP.omega_sens
#: Paper Table 2 / docs/model.md §M19, §M16 gains [k, k_dot, k_ddot] as printed.
TABLE2_GAINS = {
    "lean": (200.0, 39.9604, 0.9513),
    "yaw": (50.0, 15.6068, 0.4357),
    "position": (3.3528, 3.9012, 0.7114),
}
POSITION_TABLE2 = TABLE2_GAINS["position"]


@dataclass(frozen=True)
class ChainDesign:
    """LQR design inputs of one channel (docs/model.md §M25).

    Attributes
    ----------
    lag : float
        T_h, s: first-order lag of the ideally inverted loop.
    e_max : tuple of 3 floats
        Admissible errors [e, e_dot, e_ddot] in channel units (rad, rad/s, rad/s^2 or m, ...).
    nu_max : float
        Admissible pseudo-control increment, channel units / s^2.
    """

    lag: float
    e_max: tuple = (0.005, 0.035, 2.0)
    nu_max: float = 1.0

    def __post_init__(self):
        """Validate the error and input limits and the lag."""
        e = tuple(float(v) for v in self.e_max)
        if len(e) != 3 or not all(math.isfinite(v) and v > 0 for v in e):
            raise InputError(f"e_max must be three positive numbers, got {self.e_max!r}")
        if not (math.isfinite(self.lag) and self.lag > 0):
            raise InputError(f"lag T_h must be a positive number of seconds, got {self.lag!r}")
        if not (math.isfinite(self.nu_max) and self.nu_max > 0):
            raise InputError(f"nu_max must be positive, got {self.nu_max!r}")
        object.__setattr__(self, "e_max", e)
        object.__setattr__(self, "lag", float(self.lag))
        object.__setattr__(self, "nu_max", float(self.nu_max))

    def with_lag(self, lag: float) -> ChainDesign:
        """Return a copy with the same error/input limits and another lag T_h."""
        return dataclasses.replace(self, lag=lag)


#: Table 2 lean (reduced-attitude) design inputs (docs/model.md §M25).
LEAN_TABLE2 = ChainDesign(lag=0.032, e_max=(0.005, 0.035, 2.0), nu_max=1.0)
#: Table 2 yaw design inputs (docs/model.md §M25).
YAW_TABLE2 = ChainDesign(lag=0.032, e_max=(0.02, 0.1, 4.0), nu_max=1.0)


@dataclass(frozen=True)
class ReferenceModelDesign:
    """Reference models and delay filters of the inner/outer loop (docs/model.md §M16, §M18).

    Attributes
    ----------
    lean_omega, lean_zeta : float
        Lean reference PT2, rad/s and -. Table 2: omega_n = 15, zeta_n = 1.
    vertical_omega, vertical_zeta : float
        Vertical-acceleration reference PT2 (same design as the lean reference).
    yaw_rate_tc : float
        Yaw-rate reference PT1 time constant, s.
    t_mot : float
        Controller motor-model time constant, s.
    omega_sf, zeta_sf : float
        Sensor filter PT2, rad/s and -.
    """

    lean_omega: float = _CP.leanfreq
    lean_zeta: float = _CP.leandamp
    vertical_omega: float = _CP.vertfreq
    vertical_zeta: float = _CP.vertdamp
    yaw_rate_tc: float = _CP.yawratetc
    t_mot: float = CONTROLLER_T_MOT
    omega_sf: float = CONTROLLER_OMEGA_SF
    zeta_sf: float = _CP.zeta_sens

    def controller_params(self, base: ControllerParams | None = None) -> ControllerParams:
        """ControllerParams with these reference-model, motor-model and sensor-filter values."""
        return dataclasses.replace(
            base or ControllerParams(),
            leanfreq=self.lean_omega,
            leandamp=self.lean_zeta,
            vertfreq=self.vertical_omega,
            vertdamp=self.vertical_zeta,
            yawratetc=self.yaw_rate_tc,
            t_mot=self.t_mot,
            omega_sens=self.omega_sf,
            zeta_sens=self.zeta_sf,
        )

    @property
    def t_att(self) -> float:
        """Attitude reference delay T_att = T_mot + 2/omega_sf, s (docs/model.md §M18)."""
        return derived_lag(self.t_mot, self.omega_sf)

    @property
    def delay_omega(self) -> float:
        """Natural frequency 2/T_att of the three attitude delay PT2 filters (zeta = 1), rad/s."""
        return 2.0 / self.t_att

    @property
    def t_inner(self) -> float:
        """Position reference delay T_inner = 2/omega_n + T_att, s (docs/model.md §M16)."""
        return 2.0 / self.lean_omega + self.t_att

    def to_dict(self) -> dict:
        """Return the reference models and delay filters as a JSON-ready dict."""
        return {
            "lean": {"omega": self.lean_omega, "zeta": self.lean_zeta},
            "vertical": {"omega": self.vertical_omega, "zeta": self.vertical_zeta},
            "yaw_rate": {"time_constant": self.yaw_rate_tc},
            "attitude_delay": {"T_att": self.t_att, "omega": self.delay_omega, "zeta": 1.0},
            "position_delay": {"T_inner": self.t_inner, "omega": 2.0 / self.t_inner, "zeta": 1.0},
            "sensor_filter": {"omega": self.omega_sf, "zeta": self.zeta_sf},
            "motor_model": {"T_mot": self.t_mot},
        }


def derived_lag(t_mot: float = CONTROLLER_T_MOT, omega_sf: float = CONTROLLER_OMEGA_SF) -> float:
    """Lag of the ideally inverted loop, ``T_h = T_mot + 2/omega_sf`` (s).

    ``2/omega_sf`` is the group delay of the PT2 sensor filter with zeta = 1 at low frequency.

    Parameters
    ----------
    t_mot : float
        Motor-model time constant T_mot of the controller, s (default :data:`CONTROLLER_T_MOT`).
    omega_sf : float
        Natural frequency of the PT2 sensor filter, rad/s (default :data:`CONTROLLER_OMEGA_SF`).

    Returns
    -------
    float
        T_h, s.

    Raises
    ------
    InputError
        If ``t_mot`` or ``omega_sf`` is not positive.
    """
    if not (t_mot > 0 and omega_sf > 0):
        raise InputError(f"T_mot and omega_sf must be positive, got {t_mot!r}, {omega_sf!r}")
    return float(t_mot) + 2.0 / float(omega_sf)


def motor_time_constants(vehicle) -> dict:
    """Motor time constants of a vehicle at its healthy hover, s.

    Returns
    -------
    dict
        ``paper``: ``R J / K_T^2`` (paper Eq. 21, drag torque neglected);
        ``linearized``: ``J / (K_T^2/R + 2 d w_h)``, the rotor-speed time constant of Eq. 7
        linearised at the hover speed ``w_h`` (mean over the rotors);
        ``controller``: the controller's value (docs/model.md §M20).
    """
    from relaxhover.trim import hover_trim

    m, r = vehicle.motor, vehicle.rotors
    w_h = hover_trim(vehicle).rotor_speed
    kt2r = m.torque_constant**2 / m.resistance
    lin = r.inertia / (kt2r + 2.0 * r.drag_coefficient * w_h)
    return {
        "paper": float(np.mean(r.inertia / kt2r)),
        "linearized": float(np.mean(lin)),
        "controller": CONTROLLER_T_MOT,
    }


def chain_plant(lag: float) -> control.StateSpace:
    """Ideally inverted channel ``x = [e, e_dot, e_ddot]``, input ``w = -Delta_nu`` (module docstring)."""
    if not lag > 0:
        raise InputError(f"lag T_h must be positive, got {lag!r}")
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0 / lag]])
    b = np.array([[0.0], [0.0], [1.0 / lag]])
    return control.ss(
        a,
        b,
        np.eye(3),
        np.zeros((3, 1)),
        states=["e", "e_dot", "e_ddot"],
        inputs=["w"],
        outputs=["e", "e_dot", "e_ddot"],
        name="ideal_chain",
    )


def lqr_gains(design: ChainDesign, solver: str = "control") -> np.ndarray:
    """LQR gains ``[k, k_dot, k_ddot]`` of docs/model.md §M25.

    Parameters
    ----------
    design : ChainDesign
        Lag T_h (s) of the ideally inverted loop and the error/input limits that set ``Q`` and ``R``.
    solver : {"control", "scipy"}
        ``control.lqr`` or an explicit ``scipy.linalg.solve_continuous_are`` + ``K = R^-1 B^T P``.

    Returns
    -------
    (3,) ndarray
        ``K = [k, k_dot, k_ddot]`` in pseudo-control per unit error: 1/s^2, 1/s, - (per unit of the channel).

    Raises
    ------
    InputError
        If ``solver`` is neither ``"control"`` nor ``"scipy"``.
    """
    sys = chain_plant(design.lag)
    q = np.diag(1.0 / np.square(design.e_max))
    r = np.array([[1.0 / design.nu_max**2]])
    if solver == "control":
        k, _, _ = control.lqr(sys.A, sys.B, q, r)
    elif solver == "scipy":
        p = scipy.linalg.solve_continuous_are(sys.A, sys.B, q, r)
        k = np.linalg.solve(r, sys.B.T @ p)
    else:
        raise InputError(f"LQR solver must be 'control' or 'scipy', got {solver!r}")
    return np.asarray(k, dtype=float).ravel()


def characteristic_polynomial(lag: float, gains) -> np.ndarray:
    """Closed-loop characteristic polynomial ``[1, (1+k_ddot)/T_h, k_dot/T_h, k/T_h]``.

    Parameters
    ----------
    lag : float
        T_h, s.
    gains : 3 floats
        Feedback gains ``[k, k_dot, k_ddot]`` (1/s^2, 1/s, -).

    Returns
    -------
    (4,) ndarray
        Coefficients of ``s^3, s^2, s, 1`` (1, 1/s, 1/s^2, 1/s^3), highest power first as for ``numpy.roots``.
    """
    k1, k2, k3 = (float(g) for g in gains)
    return np.array([1.0, (1.0 + k3) / lag, k2 / lag, k1 / lag])


def closed_loop_poles(lag: float, gains) -> np.ndarray:
    """Eigenvalues of ``A - B K`` (1/s), sorted by real part.

    Parameters
    ----------
    lag : float
        T_h, s.
    gains : 3 floats
        Feedback gains ``K = [k, k_dot, k_ddot]`` (1/s^2, 1/s, -).

    Returns
    -------
    (3,) complex ndarray
        Continuous closed-loop poles of the ideally inverted loop, 1/s, by real part, then imaginary part.
    """
    sys = chain_plant(lag)
    ev = np.linalg.eigvals(sys.A - sys.B @ np.asarray(gains, dtype=float).reshape(1, 3))
    return ev[np.lexsort((ev.imag, ev.real))]


def place_gains(lag: float, poles) -> np.ndarray:
    """Gains that give the ideally inverted loop exactly the requested closed-loop poles.

    Matches ``prod(s - p_i) = s^3 + a2 s^2 + a1 s + a0`` to the characteristic polynomial
    (module docstring): ``k = T_h a0``, ``k_dot = T_h a1``, ``k_ddot = T_h a2 - 1``.

    Parameters
    ----------
    lag : float
        T_h, s.
    poles : 3 complex numbers
        Closed-loop poles, 1/s; complex ones in conjugate pairs, all in the open left half-plane.

    Returns
    -------
    (3,) ndarray
        Gains ``[k, k_dot, k_ddot]`` (1/s^2, 1/s, -).

    Raises
    ------
    InputError
        If the poles are not three finite numbers in the open left half-plane in conjugate pairs, or
        ``lag`` is not positive.
    """
    p = np.asarray(poles, dtype=complex).ravel()
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise InputError(f"pole placement needs three finite poles, got {poles!r}")
    if np.any(p.real >= 0):
        raise InputError(f"poles must lie in the open left half-plane, got {np.round(p, 4).tolist()}")
    coef = np.poly(p)
    if np.max(np.abs(coef.imag)) > 1e-9 * np.max(np.abs(coef)):
        raise InputError("complex poles must come in conjugate pairs")
    a2, a1, a0 = coef.real[1:]
    if not lag > 0:
        raise InputError(f"lag T_h must be positive, got {lag!r}")
    return np.array([lag * a0, lag * a1, lag * a2 - 1.0])


def chain_margins(lag: float, gains) -> dict:
    """Margins of the continuous ideally inverted loop, broken at the pseudo-control input.

    ``L(s) = K (sI - A)^-1 B``. Returns gain margin (dB, inf if the phase never crosses -180 deg),
    phase margin (deg), crossover frequency (rad/s).

    Parameters
    ----------
    lag : float
        T_h, s.
    gains : 3 floats
        Feedback gains ``K = [k, k_dot, k_ddot]`` (1/s^2, 1/s, -).

    Returns
    -------
    dict
        ``gain_margin_db`` (dB, inf if the phase never crosses -180 deg), ``phase_margin_deg`` (deg),
        ``crossover_rad_s`` (gain crossover, rad/s) and ``phase_crossover_rad_s`` (rad/s, NaN if none).
    """
    sys = chain_plant(lag)
    loop = control.ss(sys.A, sys.B, np.asarray(gains, dtype=float).reshape(1, 3), 0.0)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(loop)
    return {
        "gain_margin_db": float(20 * np.log10(gm)) if np.isfinite(gm) and gm > 0 else math.inf,
        "phase_margin_deg": float(pm),
        "crossover_rad_s": float(wgc),
        "phase_crossover_rad_s": float(wpc) if np.isfinite(wpc) else math.nan,
    }


def default_place_poles(channel: str, refmodel: ReferenceModelDesign | None = None) -> np.ndarray:
    """Default pole-placement poles (LADAC ``ndiFeedbackGainPlace`` convention, docs/model.md §M25).

    Lean: triple pole at ``-omega_n`` of the lean reference model; yaw: triple pole at
    ``-1/T_yaw`` of the yaw-rate reference model. (1/s)

    Parameters
    ----------
    channel : {"lean", "yaw"}
        Channel whose reference model sets the poles.
    refmodel : ReferenceModelDesign, optional
        Reference models (default :class:`ReferenceModelDesign`, the controller's).

    Returns
    -------
    (3,) ndarray
        The triple real pole, 1/s.

    Raises
    ------
    InputError
        If ``channel`` is neither ``"lean"`` nor ``"yaw"``.
    """
    rm = refmodel or ReferenceModelDesign()
    if channel == "lean":
        return np.full(3, -rm.lean_omega)
    if channel == "yaw":
        return np.full(3, -1.0 / rm.yaw_rate_tc)
    raise InputError(f"unknown channel {channel!r} (lean or yaw)")


@dataclass(frozen=True, eq=False)
class GainDesign:
    """Result of :func:`design_gains`.

    Attributes
    ----------
    method : str
        ``"lqr"`` or ``"place"``.
    lean, yaw, position : (3,) ndarray
        Gains [k, k_dot, k_ddot]; lean in 1/s^2, 1/s, - (per unit lean component), yaw idem per rad,
        position per m.
    position_source : str
        Always states that the position gains are tabulated (Table 2), not designed.
    lags : dict
        T_h used per channel, s.
    design_inputs : dict
        LQR error/input limits or the requested poles per channel.
    poles : dict
        Continuous closed-loop poles of the ideally inverted loop per channel, 1/s.
    reference_model : ReferenceModelDesign
    margins : dict
        Per channel: margins of the ideal continuous loop (``ideal``) and, if computed, of the
        discrete loop with motor, sensor filter and delays (``discrete``, added by
        ``analysis.design.loops.with_discrete_margins``).
    table2 : dict
        Paper Table 2 gains for comparison.
    """

    method: str
    lean: np.ndarray
    yaw: np.ndarray
    position: np.ndarray
    position_source: str
    lags: dict
    design_inputs: dict
    poles: dict
    reference_model: ReferenceModelDesign
    margins: dict = field(default_factory=dict)
    table2: dict = field(default_factory=lambda: dict(TABLE2_GAINS))
    vehicle: str = ""

    def to_dict(self) -> dict:
        """Return the design as a JSON-ready dict (the ``relaxhover gains --json`` output)."""
        return {
            "vehicle": self.vehicle,
            "method": self.method,
            "lean": self.lean.tolist(),
            "yaw": self.yaw.tolist(),
            "position": self.position.tolist(),
            "position_source": self.position_source,
            "lags": dict(self.lags),
            "design_inputs": self.design_inputs,
            "poles": {k: [[float(p.real), float(p.imag)] for p in v] for k, v in self.poles.items()},
            "reference_model": self.reference_model.to_dict(),
            "margins": self.margins,
            "table2": {k: list(v) for k, v in self.table2.items()},
        }


def _resolve_lag(lag, refmodel: ReferenceModelDesign, table_value: float) -> float:
    if lag is None or lag == "table":
        return table_value
    if lag == "derived":
        return refmodel.t_att
    try:
        val = float(lag)
    except (TypeError, ValueError):
        raise InputError(f"lag must be 'table', 'derived' or a number of seconds, got {lag!r}") from None
    if not (math.isfinite(val) and val > 0):
        raise InputError(f"lag must be a positive number of seconds, got {lag!r}")
    return val


def design_gains(
    method: str = "lqr",
    *,
    lean: ChainDesign = LEAN_TABLE2,
    yaw: ChainDesign = YAW_TABLE2,
    lag=None,
    lean_poles=None,
    yaw_poles=None,
    refmodel: ReferenceModelDesign | None = None,
    vehicle=None,
) -> GainDesign:
    """Design lean and yaw gains; position gains are the tabulated ones.

    Parameters
    ----------
    method : {"lqr", "place"}
        LQR (:func:`lqr_gains`) or pole placement (:func:`place_gains`) for the lean and yaw channels.
    lean, yaw : ChainDesign
        LQR design inputs (default: Table 2 inputs, docs/model.md §M25).
    lag : None, "table", "derived" or float
        Overrides T_h of both channels: ``"derived"`` = ``T_mot + 2/omega_sf`` of ``refmodel``.
    lean_poles, yaw_poles : 3 complex, optional
        Poles for ``method="place"`` (default :func:`default_place_poles`).
    refmodel : ReferenceModelDesign, optional
        Reference models, motor-model time constant and sensor filter (default :class:`ReferenceModelDesign`,
        the controller's); they give the ``"derived"`` lag and the default poles of ``method="place"``.
    vehicle : Vehicle, optional
        Records the vehicle's motor time constants in ``design_inputs["lag_sources"]``.

    Returns
    -------
    GainDesign
        ``margins[channel]["ideal"]`` holds the margins of the continuous chain; the margins of the
        discrete loop are added by :func:`analysis.design.loops.with_discrete_margins`.
    """
    rm = refmodel or ReferenceModelDesign()
    lags = {"lean": _resolve_lag(lag, rm, lean.lag), "yaw": _resolve_lag(lag, rm, yaw.lag)}
    designs = {"lean": lean.with_lag(lags["lean"]), "yaw": yaw.with_lag(lags["yaw"])}
    gains, inputs = {}, {}
    if method == "lqr":
        for ch, d in designs.items():
            gains[ch] = lqr_gains(d)
            inputs[ch] = {"lag": d.lag, "e_max": list(d.e_max), "nu_max": d.nu_max}
    elif method == "place":
        for ch, req in (("lean", lean_poles), ("yaw", yaw_poles)):
            poles = default_place_poles(ch, rm) if req is None else np.asarray(req, dtype=complex)
            gains[ch] = place_gains(lags[ch], poles)
            inputs[ch] = {"lag": lags[ch], "poles": [[float(p.real), float(p.imag)] for p in poles]}
    else:
        raise InputError(f"design method must be 'lqr' or 'place', got {method!r}")
    margins = {ch: {"ideal": chain_margins(lags[ch], gains[ch])} for ch in gains}
    if vehicle is not None:
        inputs["lag_sources"] = {
            "table_s": LEAN_TABLE2.lag,
            "derived_T_mot_plus_2_over_omega_sf_s": rm.t_att,
            "motor_time_constants_s": motor_time_constants(vehicle),
        }
    return GainDesign(
        method=method,
        lean=gains["lean"],
        yaw=gains["yaw"],
        position=np.array(POSITION_TABLE2),
        position_source=(
            "tabulated (paper Table 2), not designed: no round LQR inputs reproduce them (docs/model.md §M25)"
        ),
        lags=lags,
        design_inputs=inputs,
        poles={ch: closed_loop_poles(lags[ch], g) for ch, g in gains.items()},
        reference_model=rm,
        margins=margins,
        vehicle=getattr(vehicle, "name", "") if vehicle is not None else "",
    )
