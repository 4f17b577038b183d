"""Sensors in the closed loop: the measured plant state that the controller sees (see docs/model.md, Sensors).

The controller reads body rates, the NED velocity ``M_bg^T V_Kb``, the NED position and ``M_bg`` from the
plant state. A sensor model maps the true plant state ``x`` to a *measured* state ``x_m`` (same layout) at
every controller sample ``t_k`` and the controller is called on ``x_m``; the controller itself is unchanged.

Gyro (body rates, FRD, rad/s), per axis::

    y_k = clip(Omega(t_k - D h) + b + sigma_g n_k, -R_g, R_g)

with the range ``R_g`` (``gyro_range_deg_s``, e.g. 2000 deg/s; default None = no clipping), the constant bias
``b``, white noise of standard deviation ``sigma_g`` per controller sample (``n_k`` standard normal) and a
transport delay of ``D`` plant steps ``h`` (``gyro_delay_s = D h``; a delay of ``q`` whole controller
samples is ``q * Ts``). The delayed samples are carried in a first-in first-out buffer in the loop state.

Accelerometer (specific force ``f_b = F_b / m``, FRD, m/s^2; body aerodynamics are not modelled, so
``f_b`` is the rotor force over the mass). The controller differentiates the measured velocity to obtain
its acceleration, so the accelerometer acts through the velocity: the measured velocity is that of an
inertial complementary filter whose high-frequency part comes from the accelerometer. Its error
``d`` (NED, m/s) obeys::

    e_k = M_bg^T (clip(f_b + sigma_a m_k, -R_a, R_a) - f_b)
    d_k = a d_{k-1} + Ts e_k,     a = exp(-Ts / tau_a)

and ``V_Kb,m = V_Kb + M_bg d_k``: the accelerometer error (clipping at ``accel_range_g`` times 9.80665
m/s^2, white noise of ``accel_noise`` m/s^2 per sample) enters the measured acceleration one for one and
fades out of the velocity with the blending time constant ``tau_a`` (``accel_blend_s``).

Attitude estimator (``attitude``): ``"ideal"`` passes the true attitude ``q_bg``; ``"complementary"``
replaces it by the estimate ``q_hat`` of an explicit complementary filter on the unit quaternions
(Mahony, Hamel and Pflimlin 2008), run at the controller rate from the gyro reading ``y_k`` (as the
controller receives it: bias, noise, clipping, delay) and the measured specific force ``f_m,k`` (noise and
clipping of the accelerometer model above)::

    v_m   = -f_m,k / |f_m,k|                 measured "down" (body, unit; 0 if f_m,k = 0)
    v_hat = M_bg(q_hat_k) [0, 0, 1]^T        estimated "down" (body)
    w_mes = v_m x v_hat                      rad, tilt correction direction
    w_k   = y_k - b_hat_k + k_P w_mes        rad/s
    q_hat_k+1 = normalise(q_hat_k (x) [cos(|w_k| Ts / 2), sin(|w_k| Ts / 2) w_k / |w_k|])
    b_hat_k+1 = b_hat_k - Ts k_I w_mes

with the gains ``k_P`` (``attitude_gain``, rad/s, default 1) and ``k_I`` (``attitude_integral_gain``,
rad/s^2, default 0: no bias state). The rotation increment is the exact integral of the held rate ``w_k``
over ``Ts``. ``q_hat_0`` is the true initial attitude, ``b_hat_0 = 0``. The controller reads the
estimate (``M_bg(q_hat_k)``) and the NED velocity of the velocity model above, unchanged: the body
velocity of the measured state is ``M_bg(q_hat_k) (M_bg^T V_Kb + d_k)``. Without body aerodynamics the
specific force is along body ``-z``, so ``v_m = [0, 0, 1]`` and the correction pulls the estimate toward
"body z vertical" with the time constant ``1 / k_P`` (small tilts): a spinning vehicle whose spin axis,
not its body z axis, is vertical is estimated with a tilt error.

Noise is deterministic: the standard normals ``n_k, m_k`` of a run come from
``numpy.random.default_rng(seed)``, drawn in time order, gyro axes first (:func:`noise_block`).
With every effect off (:meth:`SensorConfig.ideal`) the measured state is the true state and the closed
loop is the one without sensors, bit for bit; ``attitude="ideal"`` leaves every other setting's numbers
as they are without the estimator.
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass, replace

import casadi as ca
import numpy as np

from .errors import InputError
from .frames import dcm_from_quat, quat_rate_matrix
from .plant import StateLayout

__all__ = [
    "STANDARD_GRAVITY",
    "ATTITUDE_ESTIMATORS",
    "SensorConfig",
    "SensorModel",
    "parse_gyro_range",
    "parse_sensor_noise",
    "noise_block",
]

#: m/s^2, the unit "g" of the accelerometer range.
STANDARD_GRAVITY = 9.80665
#: Attitude sources of :attr:`SensorConfig.attitude`: the true attitude, or the complementary filter.
ATTITUDE_ESTIMATORS = ("ideal", "complementary")


def _finite(value, name, *, positive=False, nonneg=False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"sensor setting {name}: expected a number, got {value!r}") from None
    if not math.isfinite(v) or (positive and v <= 0) or (nonneg and v < 0):
        bound = "> 0" if positive else ">= 0"
        raise InputError(f"sensor setting {name}: must be a finite number {bound}, got {value!r}")
    return v


@dataclass(frozen=True)
class SensorConfig:
    """Gyro and accelerometer settings (see the module docstring for the equations).

    Attributes
    ----------
    gyro_range_deg_s : float or None
        Gyro full scale, deg/s (default None: no clipping, as every other effect is off by default).
    gyro_noise : float
        Gyro white noise, rad/s standard deviation per controller sample (default 0).
    gyro_bias : tuple of 3 floats
        Constant gyro bias [p, q, r], rad/s, FRD (default 0).
    gyro_delay_s : float
        Gyro transport delay, s; a non-negative integer multiple of the plant step (default 0).
    accel_range_g : float or None
        Accelerometer full scale in units of 9.80665 m/s^2 (default None = no clipping).
    accel_noise : float
        Accelerometer white noise, m/s^2 standard deviation per controller sample (default 0).
    accel_blend_s : float
        Time constant of the velocity complementary filter, s (default 0.5).
    attitude : {"ideal", "complementary"}
        Attitude the controller reads: the true ``q_bg`` (default) or the complementary-filter estimate.
    attitude_gain : float
        Accelerometer correction gain ``k_P`` of the complementary filter, rad/s (default 1.0: time
        constant 1 s for small tilts); 0 = gyro integration only. Unused with ``attitude="ideal"``.
    attitude_integral_gain : float
        Integral (gyro-bias) gain ``k_I`` of the complementary filter, rad/s^2 (default 0: no bias
        estimate). Unused with ``attitude="ideal"``.
    """

    gyro_range_deg_s: float | None = None
    gyro_noise: float = 0.0
    gyro_bias: tuple = (0.0, 0.0, 0.0)
    gyro_delay_s: float = 0.0
    accel_range_g: float | None = None
    accel_noise: float = 0.0
    accel_blend_s: float = 0.5
    attitude: str = "ideal"
    attitude_gain: float = 1.0
    attitude_integral_gain: float = 0.0

    def __post_init__(self):
        """Validate the settings (InputError on bad input)."""
        if self.gyro_range_deg_s is not None:
            object.__setattr__(self, "gyro_range_deg_s", _finite(self.gyro_range_deg_s, "gyro range", positive=True))
        if self.accel_range_g is not None:
            object.__setattr__(self, "accel_range_g", _finite(self.accel_range_g, "accel range", positive=True))
        object.__setattr__(self, "gyro_noise", _finite(self.gyro_noise, "gyro noise", nonneg=True))
        object.__setattr__(self, "accel_noise", _finite(self.accel_noise, "accel noise", nonneg=True))
        object.__setattr__(self, "gyro_delay_s", _finite(self.gyro_delay_s, "gyro delay", nonneg=True))
        object.__setattr__(self, "accel_blend_s", _finite(self.accel_blend_s, "accel blend time", positive=True))
        if self.attitude not in ATTITUDE_ESTIMATORS:
            raise InputError(
                f"sensor setting attitude: expected one of {', '.join(ATTITUDE_ESTIMATORS)}, got {self.attitude!r}"
            )
        object.__setattr__(self, "attitude_gain", _finite(self.attitude_gain, "attitude gain", nonneg=True))
        object.__setattr__(
            self,
            "attitude_integral_gain",
            _finite(self.attitude_integral_gain, "attitude integral gain", nonneg=True),
        )
        try:
            bias = np.atleast_1d(np.asarray(self.gyro_bias, dtype=float))
            bias = np.repeat(bias, 3) if bias.shape == (1,) else bias
        except (TypeError, ValueError):
            bias = None
        if bias is None or bias.shape != (3,) or not np.all(np.isfinite(bias)):
            raise InputError(f"sensor setting gyro bias: expected 1 or 3 finite numbers, got {self.gyro_bias!r}")
        object.__setattr__(self, "gyro_bias", tuple(float(b) for b in bias))

    @classmethod
    def ideal(cls) -> SensorConfig:
        """Perfect sensors: no range, noise, bias or delay (the controller sees the true state)."""
        return cls(gyro_range_deg_s=None)

    @property
    def is_ideal(self) -> bool:
        """True if the measured state equals the true state (the estimator gains count only when it is on)."""
        ideal = SensorConfig.ideal()
        if self.attitude == "ideal":
            ideal = replace(ideal, attitude_gain=self.attitude_gain, attitude_integral_gain=self.attitude_integral_gain)
        return self == ideal

    def delay_substeps(self, plant_rate: float) -> int:
        """Gyro delay in plant steps of ``1/plant_rate`` s (InputError if not an integer multiple)."""
        d = self.gyro_delay_s * float(plant_rate)
        if abs(d - round(d)) > 1e-6:
            raise InputError(
                f"gyro delay {self.gyro_delay_s:g} s is not a multiple of the plant step 1/{float(plant_rate):g} s"
            )
        return int(round(d))

    def structure(self, plant_rate: float) -> tuple:
        """Hashable structure (which effects exist); runs with equal structure share one compiled loop."""
        return (
            self.gyro_range_deg_s is not None,
            self.gyro_noise > 0,
            any(b != 0 for b in self.gyro_bias),
            self.delay_substeps(plant_rate),
            self.accel_range_g is not None or self.accel_noise > 0,
            self.accel_range_g is not None,
            self.accel_noise > 0,
            self.attitude == "complementary",
            self.attitude == "complementary" and self.attitude_integral_gain > 0,
        )

    def to_dict(self) -> dict:
        """Plain-Python settings (for meta.json)."""
        d = asdict(self)
        d["gyro_bias"] = list(self.gyro_bias)
        return d


def parse_gyro_range(text) -> float | None:
    """``"2000"`` -> 2000.0 deg/s; ``"none"``/``"off"``/None -> None (no clipping)."""
    if text is None or str(text).strip().lower() in ("none", "off", "inf"):
        return None
    return _finite(text, "gyro range (deg/s)", positive=True)


_NOISE_RE = re.compile(r"^\s*(gyro|accel)\s*=\s*(\S+?)\s*$")


def parse_sensor_noise(text) -> dict:
    """``"gyro=0.01,accel=0.05"`` -> ``{"gyro_noise": 0.01, "accel_noise": 0.05}``.

    Standard deviations per controller sample: gyro in rad/s, accelerometer in m/s^2.
    """
    out = {}
    if text is None or not str(text).strip():
        return out
    for part in str(text).split(","):
        m = _NOISE_RE.match(part)
        if not m:
            raise InputError(f"sensor noise: expected gyro=STD and/or accel=STD separated by commas, got {part!r}")
        key = f"{m.group(1)}_noise"
        if key in out:
            raise InputError(f"sensor noise: {m.group(1)} given twice")
        out[key] = _finite(m.group(2), f"{m.group(1)} noise", nonneg=True)
    return out


def noise_block(rng: np.random.Generator, steps: int, n_channels: int) -> np.ndarray:
    """Next ``(steps, n_channels)`` standard normals of a run's stream (time order, channels fastest).

    Parameters
    ----------
    rng : numpy.random.Generator
        The run's stream (``numpy.random.default_rng(seed)``); advanced by the draw.
    steps : int
        Number of controller steps.
    n_channels : int
        Standard normals per step (:attr:`SensorModel.n_noise`).

    Returns
    -------
    ndarray
        ``(steps, n_channels)`` standard normals, or ``(steps, 1)`` zeros for ``n_channels == 0`` (nothing
        drawn).
    """
    if n_channels == 0:
        return np.zeros((steps, 1))
    return rng.standard_normal((steps, n_channels))


class SensorModel:
    """Symbolic sensor transformation for one sensor structure (see :meth:`SensorConfig.structure`).

    Parameters
    ----------
    structure : tuple
        From :meth:`SensorConfig.structure`.
    layout : StateLayout
        Plant state layout.
    ts : float
        Controller sample time, s.
    substeps : int
        Plant steps per controller step.

    Attributes
    ----------
    nxs : int
        Sensor state size (>= 1; a zero placeholder when nothing is carried). Layout: the gyro buffer
        (``3 * buffer_len``, oldest sample first), the velocity error ``d`` (3, NED, m/s; with an
        accelerometer error), the attitude estimate ``q_hat`` (4, scalar first; with the complementary
        filter) and its gyro-bias estimate ``b_hat`` (3, rad/s, FRD; with ``k_I > 0``).
    n_noise : int
        Standard normals per controller step (gyro axes, then accelerometer axes).
    n_par : int
        Size of the numeric parameter vector (:meth:`parameters`): 8, plus ``k_P, k_I`` with the
        complementary filter.
    sample_substep : int
        Plant step index within a controller step at which the gyro buffer is filled.
    accel : bool
        The loop must pass the true specific force to :meth:`measure` (accelerometer error or attitude
        estimator).
    attitude : bool
        The complementary attitude filter is on.
    """

    def __init__(self, structure: tuple, layout: StateLayout, ts: float, substeps: int):
        structure = tuple(structure)
        if len(structure) == 7:  # a structure without the attitude entries: the true attitude
            structure = (*structure, False, False)
        self.structure = structure
        (self.clip_g, self.noise_g, self.bias_g, delay, self.vel_filter, self.clip_a, self.noise_a) = structure[:7]
        self.attitude, self.attitude_bias = bool(structure[7]), bool(structure[8])
        self.accel = bool(self.vel_filter or self.attitude)
        self.layout = layout
        self.ts = float(ts)
        self.substeps = int(substeps)
        q, r = divmod(int(delay), self.substeps)
        self.buffer_len = q + (1 if r else 0)
        self.sample_substep = (self.substeps - r) % self.substeps
        self._off_d = 3 * self.buffer_len
        self._off_q = self._off_d + (3 if self.vel_filter else 0)
        self._off_b = self._off_q + (4 if self.attitude else 0)
        self._n_state = self._off_b + (3 if self.attitude_bias else 0)
        self.nxs = max(1, self._n_state)
        self.n_noise = (3 if self.noise_g else 0) + (3 if self.noise_a else 0)
        # parameters: [R_g rad/s, sigma_g, b(3), R_a m/s^2, sigma_a, a] (+ [k_P rad/s, k_I rad/s^2])
        self.n_par = 8 + (2 if self.attitude else 0)

    @property
    def is_ideal(self) -> bool:
        """True if the structure has no effect at all."""
        return self._n_state == 0 and not (self.clip_g or self.noise_g or self.bias_g)

    def parameters(self, cfg: SensorConfig) -> np.ndarray:
        """Numeric parameter vector of ``cfg`` (size :attr:`n_par`)."""
        rg = np.deg2rad(cfg.gyro_range_deg_s) if cfg.gyro_range_deg_s is not None else np.inf
        ra = cfg.accel_range_g * STANDARD_GRAVITY if cfg.accel_range_g is not None else np.inf
        alpha = math.exp(-self.ts / cfg.accel_blend_s)
        par = [rg, cfg.gyro_noise, *cfg.gyro_bias, ra, cfg.accel_noise, alpha]
        if self.attitude:
            par += [cfg.attitude_gain, cfg.attitude_integral_gain]
        return np.array(par)

    def initial_state(self, x0, par) -> np.ndarray:
        """Sensor state at t = 0.

        The gyro buffer holds the reading of the initial rate (bias and range applied, no noise), the
        velocity error is 0, the attitude estimate is the true initial attitude (normalised) and the
        bias estimate 0.

        Parameters
        ----------
        x0 : (nx,) plant state at t = 0
        par : (n_par,) parameters from :meth:`parameters`

        Returns
        -------
        ndarray, (nxs,)
            Sensor state (layout of :attr:`nxs`).
        """
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        y0 = x0[self.layout.omega_body]
        if self.bias_g:
            y0 = y0 + par[2:5]
        if self.clip_g:
            y0 = np.minimum(np.maximum(y0, -par[0]), par[0])
        parts = [np.tile(y0, self.buffer_len), np.zeros(3 if self.vel_filter else 0)]
        if self.attitude:
            q0 = x0[self.layout.quaternion_bg]
            parts.append(q0 / np.linalg.norm(q0))
        if self.attitude_bias:
            parts.append(np.zeros(3))
        xs = np.concatenate(parts)
        return xs if xs.size else np.zeros(1)

    def gyro_sample(self, omega, par, noise):
        """Gyro output for the true rate ``omega`` (bias, noise, clipping; no delay).

        Parameters
        ----------
        omega : casadi expression, (3,)
            True body rates, rad/s, FRD.
        par : casadi expression, (n_par,)
            Parameters from :meth:`parameters` (range ``par[0]``, rad/s; noise ``par[1]``, rad/s; bias
            ``par[2:5]``, rad/s).
        noise : casadi expression, (n_noise or 1,)
            Standard normals of the step (gyro axes first).

        Returns
        -------
        casadi expression, (3,)
            Gyro reading, rad/s, FRD.
        """
        y = omega
        if self.bias_g:
            y = y + par[2:5]
        if self.noise_g:
            y = y + par[1] * noise[0:3]
        if self.clip_g:
            y = ca.fmin(ca.fmax(y, -par[0]), par[0])
        return y

    def attitude_step(self, q_hat, b_hat, omega_meas, f_meas, par):
        """One complementary-filter step (module docstring): ``(q_hat_k+1, b_hat_k+1, w_mes)``.

        Parameters
        ----------
        q_hat : (4,) attitude estimate ``q_bg`` at ``t_k`` (scalar first)
        b_hat : (3,) or None, gyro-bias estimate, rad/s, FRD (None without the integral term)
        omega_meas : (3,) gyro reading ``y_k``, rad/s, FRD
        f_meas : (3,) measured specific force ``f_m,k``, m/s^2, FRD
        par : (n_par,) parameters; ``par[8] = k_P`` (rad/s), ``par[9] = k_I`` (rad/s^2)

        Returns
        -------
        q_next : (4,) estimate at ``t_k+1`` (unit norm)
        b_next : (3,) or None
        w_mes : (3,) the correction direction ``v_m x v_hat`` (dimensionless, |w_mes| = sin of the tilt error)
        """
        v_hat = dcm_from_quat(q_hat)[:, 2]
        v_m = -f_meas / ca.fmax(ca.norm_2(f_meas), 1e-9)
        w_mes = ca.cross(v_m, v_hat)
        w = omega_meas + par[8] * w_mes
        b_next = None
        if self.attitude_bias:
            w = w - b_hat
            b_next = b_hat - self.ts * par[9] * w_mes
        theta = self.ts * w
        ang = ca.norm_2(theta)
        ang_s = ca.fmax(ang, 1e-30)  # sin(a/2)/a -> 1/2 as a -> 0; theta = 0 gives the identity exactly
        p = ca.cos(ang / 2) * q_hat + (ca.sin(ang_s / 2) / ang_s) * ca.mtimes(quat_rate_matrix(theta), q_hat)
        return p / ca.norm_2(p), b_next, w_mes

    def measure(self, x, xs, par, noise, specific_force):
        """Measured state at ``t_k`` (before this step's buffer update).

        Parameters
        ----------
        x : (nx,) true plant state at ``t_k``
        xs : (nxs,) sensor state
        par : (n_par,) parameters
        noise : (n_noise or 1,) standard normals of step k (gyro axes, then accelerometer axes)
        specific_force : (3,) true specific force ``F_b / m`` at ``t_k``, m/s^2, FRD (used if :attr:`accel`)

        Returns
        -------
        x_meas : (nx,) measured state
        carry : (nxs - 3 buffer_len,) or None
            The sensor-state entries after the gyro buffer for step k+1, computed at ``t_k``: the new
            velocity error ``d_k`` (NED, m/s), the attitude estimate ``q_hat_k+1`` and bias estimate
            ``b_hat_k+1`` (those that exist); passed on to :meth:`next_state`.
        omega_meas : (3,) gyro reading fed to the controller
        """
        lay = self.layout
        if self.buffer_len:
            om_m = xs[0:3]
        else:
            om_m = self.gyro_sample(x[lay.omega_body], par, noise)
        v_b = x[lay.velocity_body]
        carry = []
        f_m = specific_force
        if self.accel:
            if self.noise_a:
                k0 = 3 if self.noise_g else 0
                f_m = f_m + par[6] * noise[k0 : k0 + 3]
            if self.clip_a:
                f_m = ca.fmin(ca.fmax(f_m, -par[5]), par[5])
        d_next = None
        if self.vel_filter:
            m_bg = dcm_from_quat(x[lay.quaternion_bg])
            e_g = ca.mtimes(m_bg.T, f_m - specific_force)
            d_prev = xs[self._off_d : self._off_d + 3]
            d_next = par[7] * d_prev + self.ts * e_g
            v_b = v_b + ca.mtimes(m_bg, d_next)
            carry.append(d_next)
        q_meas = x[lay.quaternion_bg]
        if self.attitude:
            q_hat = xs[self._off_q : self._off_q + 4]
            b_hat = xs[self._off_b : self._off_b + 3] if self.attitude_bias else None
            q_next, b_next, _ = self.attitude_step(q_hat, b_hat, om_m, f_m, par)
            carry.append(q_next)
            if b_next is not None:
                carry.append(b_next)
            # the controller turns the body velocity into NED with the estimate: keep its NED velocity
            m_bg = dcm_from_quat(x[lay.quaternion_bg])
            v_ned = ca.mtimes(m_bg.T, x[lay.velocity_body])
            if d_next is not None:
                v_ned = v_ned + d_next
            v_b = ca.mtimes(dcm_from_quat(q_hat), v_ned)
            q_meas = q_hat
        parts = [v_b, om_m]
        if self.attitude:
            parts += [q_meas, x[lay.quaternion_bg.stop :]]
        else:
            parts.append(x[lay.omega_body.stop :])
        changed = self.clip_g or self.noise_g or self.bias_g or self.buffer_len or self.accel
        x_meas = ca.vertcat(*parts) if changed else x
        return x_meas, (ca.vertcat(*carry) if carry else None), om_m

    def next_state(self, xs, omega_sampled, par, noise, carry):
        """Sensor state after step k: buffer shifted with the new gyro sample, then ``carry`` of :meth:`measure`.

        Parameters
        ----------
        xs : casadi expression, (nxs,)
            Sensor state at ``t_k``.
        omega_sampled : casadi expression, (3,)
            True body rates, rad/s, FRD, after :attr:`sample_substep` plant steps of step k (enters the gyro
            buffer with bias, noise and clipping).
        par : casadi expression, (n_par,)
            Parameters from :meth:`parameters`.
        noise : casadi expression, (n_noise or 1,)
            Standard normals of step k.
        carry : casadi expression or None
            Second output of :meth:`measure`.

        Returns
        -------
        casadi expression, (nxs,)
            Sensor state at ``t_k+1``.
        """
        parts = []
        if self.buffer_len:
            parts.append(xs[3 : 3 * self.buffer_len])
            parts.append(self.gyro_sample(omega_sampled, par, noise))
        if carry is not None:
            parts.append(carry)
        return ca.vertcat(*parts) if parts else xs
