"""Sensors in the closed loop: the measured plant state that the controller sees (see docs/model.md, Sensors).

The controller reads body rates, the NED velocity ``M_bg^T V_Kb``, the NED position and ``M_bg`` from the
plant state. A sensor model maps the true plant state ``x`` to a *measured* state ``x_m`` (same layout) at
every controller sample ``t_k`` and the controller is called on ``x_m``; the controller itself is unchanged.

Gyro (body rates, FRD, rad/s), per axis::

    y_k = clip(Omega(t_k - D h) + b + sigma_g n_k, -R_g, R_g)

with the range ``R_g`` (``gyro_range_deg_s``, default 2000 deg/s; None = no clipping), the constant bias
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

Noise is deterministic: the standard normals ``n_k, m_k`` of a run come from
``numpy.random.default_rng(seed)``, drawn in time order, gyro axes first (:func:`noise_block`).
With every effect off (:meth:`SensorConfig.ideal`) the measured state is the true state and the closed
loop is the one without sensors, bit for bit.
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass

import casadi as ca
import numpy as np

from .errors import InputError
from .frames import dcm_from_quat
from .plant import StateLayout

__all__ = [
    "STANDARD_GRAVITY",
    "SensorConfig",
    "SensorModel",
    "parse_gyro_range",
    "parse_sensor_noise",
    "noise_block",
]

#: m/s^2, the unit "g" of the accelerometer range.
STANDARD_GRAVITY = 9.80665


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
        Gyro full scale, deg/s (default 2000); None = no clipping.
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
    """

    gyro_range_deg_s: float | None = 2000.0
    gyro_noise: float = 0.0
    gyro_bias: tuple = (0.0, 0.0, 0.0)
    gyro_delay_s: float = 0.0
    accel_range_g: float | None = None
    accel_noise: float = 0.0
    accel_blend_s: float = 0.5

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
        """True if the measured state equals the true state."""
        return self == SensorConfig.ideal()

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
    """Next ``(steps, n_channels)`` standard normals of a run's stream (time order, channels fastest)."""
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
        Sensor state size (>= 1; a zero placeholder when nothing is carried).
    n_noise : int
        Standard normals per controller step (gyro axes, then accelerometer axes).
    n_par : int
        Size of the numeric parameter vector (:meth:`parameters`).
    sample_substep : int
        Plant step index within a controller step at which the gyro buffer is filled.
    """

    def __init__(self, structure: tuple, layout: StateLayout, ts: float, substeps: int):
        self.structure = tuple(structure)
        (self.clip_g, self.noise_g, self.bias_g, delay, self.accel, self.clip_a, self.noise_a) = self.structure
        self.layout = layout
        self.ts = float(ts)
        self.substeps = int(substeps)
        q, r = divmod(int(delay), self.substeps)
        self.buffer_len = q + (1 if r else 0)
        self.sample_substep = (self.substeps - r) % self.substeps
        self._n_state = 3 * self.buffer_len + (3 if self.accel else 0)
        self.nxs = max(1, self._n_state)
        self.n_noise = (3 if self.noise_g else 0) + (3 if self.noise_a else 0)
        # parameters: [R_g rad/s, sigma_g, b(3), R_a m/s^2, sigma_a, a]
        self.n_par = 8

    @property
    def is_ideal(self) -> bool:
        """True if the structure has no effect at all."""
        return self._n_state == 0 and not (self.clip_g or self.noise_g or self.bias_g)

    def parameters(self, cfg: SensorConfig) -> np.ndarray:
        """Numeric parameter vector of ``cfg`` (size :attr:`n_par`)."""
        rg = np.deg2rad(cfg.gyro_range_deg_s) if cfg.gyro_range_deg_s is not None else np.inf
        ra = cfg.accel_range_g * STANDARD_GRAVITY if cfg.accel_range_g is not None else np.inf
        alpha = math.exp(-self.ts / cfg.accel_blend_s)
        return np.array([rg, cfg.gyro_noise, *cfg.gyro_bias, ra, cfg.accel_noise, alpha])

    def initial_state(self, x0, par) -> np.ndarray:
        """Sensor state at t = 0.

        The gyro buffer holds the reading of the initial rate (bias and range applied, no noise), the
        velocity error is 0.

        Parameters
        ----------
        x0 : (nx,) plant state at t = 0
        par : (n_par,) parameters from :meth:`parameters`
        """
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        y0 = x0[self.layout.omega_body]
        if self.bias_g:
            y0 = y0 + par[2:5]
        if self.clip_g:
            y0 = np.minimum(np.maximum(y0, -par[0]), par[0])
        xs = np.concatenate([np.tile(y0, self.buffer_len), np.zeros(3 if self.accel else 0)])
        return xs if xs.size else np.zeros(1)

    def gyro_sample(self, omega, par, noise):
        """Gyro output for the true rate ``omega`` (bias, noise, clipping; no delay)."""
        y = omega
        if self.bias_g:
            y = y + par[2:5]
        if self.noise_g:
            y = y + par[1] * noise[0:3]
        if self.clip_g:
            y = ca.fmin(ca.fmax(y, -par[0]), par[0])
        return y

    def measure(self, x, xs, par, noise, specific_force):
        """Measured state at ``t_k`` (before this step's buffer update).

        Parameters
        ----------
        x : (nx,) true plant state at ``t_k``
        xs : (nxs,) sensor state
        par : (n_par,) parameters, noise : (n_noise or 1,) standard normals of step k
        specific_force : (3,) true specific force ``F_b / m`` at ``t_k``, m/s^2, FRD

        Returns
        -------
        x_meas : (nx,) measured state
        accel_next : (3,) or None, the new velocity error ``d_k`` (NED, m/s)
        omega_meas : (3,) gyro reading fed to the controller
        """
        lay = self.layout
        if self.buffer_len:
            om_m = xs[0:3]
        else:
            om_m = self.gyro_sample(x[lay.omega_body], par, noise)
        v_b = x[lay.velocity_body]
        d_next = None
        if self.accel:
            m_bg = dcm_from_quat(x[lay.quaternion_bg])
            f_m = specific_force
            if self.noise_a:
                k0 = 3 if self.noise_g else 0
                f_m = f_m + par[6] * noise[k0 : k0 + 3]
            if self.clip_a:
                f_m = ca.fmin(ca.fmax(f_m, -par[5]), par[5])
            e_g = ca.mtimes(m_bg.T, f_m - specific_force)
            d_prev = xs[3 * self.buffer_len : 3 * self.buffer_len + 3]
            d_next = par[7] * d_prev + self.ts * e_g
            v_b = v_b + ca.mtimes(m_bg, d_next)
        parts = []
        if self.accel:
            parts.append(v_b)
        else:
            parts.append(x[lay.velocity_body])
        parts.append(om_m)
        parts.append(x[lay.omega_body.stop :])
        changed = self.clip_g or self.noise_g or self.bias_g or self.buffer_len or self.accel
        x_meas = ca.vertcat(*parts) if changed else x
        return x_meas, d_next, om_m

    def next_state(self, xs, omega_sampled, par, noise, d_next):
        """Sensor state after step k: buffer shifted with the new gyro sample, velocity error ``d_k``."""
        parts = []
        if self.buffer_len:
            parts.append(xs[3 : 3 * self.buffer_len])
            parts.append(self.gyro_sample(omega_sampled, par, noise))
        if self.accel:
            parts.append(d_next)
        return ca.vertcat(*parts) if parts else xs
