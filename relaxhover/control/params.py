"""Parameters of the passive INDI + WLS controller (paper Table 2, docs/model.md §M14-§M24).

All defaults are the values of the paper's Table 2 and of docs/model.md (§M14-§M24). Derived
quantities (reference-delay time constants, position-error limit, acceleration limit) are
properties, so that overriding a primary value keeps them consistent, as in the authors' code.

Override from Python with ``dataclasses.replace(params, k_n=150.0)`` (validated again), or from a
TOML file with :meth:`ControllerParams.from_toml` (top-level keys or a ``[controller]`` table, the
field names below).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError

__all__ = ["ControllerParams"]

_EPS = 2.220446049250313e-16  # MATLAB eps, the guard used throughout the authors' code


@dataclass(frozen=True)
class ControllerParams:
    """Controller parameters (units SI, angles rad, rates rad/s).

    Attributes
    ----------
    ts : float
        Controller sample time Ts, s (docs/model.md §M14: 2.5 ms).
    omega_sens, zeta_sens : float
        Sensor-filter PT2 natural frequency (rad/s) and damping, paper Eq. (15), docs/model.md §M15
        (80*2*pi = 502.65 rad/s, 1).
    gravity : float
        g used in the specific-force magnitude of paper Eq. (24), m/s^2.
    velxymax, velumax, veldmax : float
        Horizontal, climb and descent velocity command at full stick, m/s (docs/model.md §M16).
    veltc : float
        Velocity-reference PT1 time constant, s.
    accxymax, accumax, accdmax : float
        Slope limits of the velocity reference, m/s^2 (horizontal, up, down).
    acc_cntrl_factor : float
        Feedback acceleration limit = acc_cntrl_factor * accxymax (9 m/s^2 by default).
    k_s, k_v, k_a : float
        Position-loop gains, paper Eq. (27), Table 2 (1/s^2, 1/s, -).
    leanfreq, leandamp : float
        Lean-vector reference model PT2 (rad/s, -), docs/model.md §M18.
    leanmax : float
        Tilt-command limit, rad (60 deg).
    vertfreq, vertdamp : float
        Vertical-acceleration reference model PT2 (rad/s, -), docs/model.md §M18.
    yawratemax : float
        Yaw-rate command at full stick, rad/s (300 deg/s).
    yawratetc : float
        Yaw-rate reference PT1 time constant, s.
    k_n, k_nd, k_ndd : float
        Lean-vector gains, paper Eq. (23) (1/s^2, 1/s, -).
    k_psi, k_r, k_rd : float
        Yaw gains, paper Eq. (23).
    t_mot : float
        Motor-model PT1 time constant, s (paper Eq. 21, docs/model.md §M20: 0.028 s).
    u_min, u_max : float
        Duty-cycle limits of the allocation box and of the final saturation (docs/model.md §M22, §M24).
    u_d : float
        Desired duty of the secondary WLS objective (idle, 0.1).
    w_v : tuple of 4 floats
        W_v = diag(w_p_dot, w_q_dot, w_r_dot, w_z_ddot) before the adaptive term (Table 2).
    w_u : float or tuple of floats
        Diagonal of W_u (one value for all motors or one per motor).
    gamma : float
        Primary/secondary scale factor of paper Eq. (20).
    gamma_cut : float
        Fraction of gamma removed at low throttle (docs/model.md §M22: 0.99999999).
    dwz_max, r_mid, r_range, dwz_slope : float
        Adaptive vertical weight of paper Eq. (28): Delta W_z,max (s^2/m), r_mid (rad/s),
        r_range (rad/s) and the constant 2.297 (~ atanh 0.98).
    wls_max_iter : int or None
        Number of active-set iterations unrolled in the SX allocation. QCAT uses i_max = 100; the
        default ``None`` means 4 per rotor (16 for a quadrotor); the iteration counts behind this
        choice are in docs/model.md §M22.
    wls_lambda_tol : float
        Optimality test lambda >= -tol of the active-set solver (QCAT: MATLAB eps).
    wls_warm_start : bool
        Start each allocation from the previous step's final working set (carried in the controller
        state) instead of QCAT's cold start (all free at the box centre). The optimum of the strictly
        convex box-constrained problem is unique, so both starts give the same duties up to rounding.
    wls_early_exit : bool
        True (default): the allocation stops at convergence (the iterations after the first are one
        call node of nested conditionals in the SX step), so its cost follows the iterations used.
        False: all ``wls_max_iter`` iterations are unrolled branch-free. Identical results.
    u_trim : None, float or tuple
        Duty cycle used to scale G1 (docs/model.md §M21). ``None``: the steady duty of the vehicle's hover
        trim (see ``relaxhover.control.effectiveness``); the authors' file uses 0.2830.
    eps : float
        Guard of divisions and normalisations.
    """

    ts: float = 0.0025
    omega_sens: float = 80.0 * 2.0 * math.pi
    zeta_sens: float = 1.0
    gravity: float = 9.81
    velxymax: float = 15.0
    velumax: float = 10.0
    veldmax: float = 4.0
    veltc: float = 0.6
    accxymax: float = 12.0
    accumax: float = 25.0
    accdmax: float = 4.0
    acc_cntrl_factor: float = 0.75
    k_s: float = 3.3528
    k_v: float = 3.9012
    k_a: float = 0.7114
    leanfreq: float = 15.0
    leandamp: float = 1.0
    leanmax: float = math.radians(60.0)
    vertfreq: float = 15.0
    vertdamp: float = 1.0
    yawratemax: float = math.radians(300.0)
    yawratetc: float = 0.1
    k_n: float = 200.0
    k_nd: float = 39.9604
    k_ndd: float = 0.9513
    k_psi: float = 50.0
    k_r: float = 15.6068
    k_rd: float = 0.4357
    t_mot: float = 0.028
    u_min: float = 0.1
    u_max: float = 1.0
    u_d: float = 0.1
    w_v: tuple = (10.0, 10.0, 0.01, 1.0)
    w_u: float | tuple = 1.0
    gamma: float = 1000.0
    gamma_cut: float = 0.99999999
    dwz_max: float = 300.0
    r_mid: float = 8.0
    r_range: float = 6.0
    dwz_slope: float = 2.297
    wls_max_iter: int | None = None
    wls_lambda_tol: float = _EPS
    wls_warm_start: bool = False
    wls_early_exit: bool = True
    u_trim: float | tuple | None = None
    eps: float = _EPS

    # ------------------------------------------------------------------ derived values
    @property
    def t_att(self) -> float:
        """Attitude reference delay T_att = T_mot + 2/omega_sens, s (docs/model.md §M18: 0.0319789 s)."""
        return self.t_mot + 2.0 / self.omega_sens

    @property
    def t_inner(self) -> float:
        """Position reference delay T_inner = 2/leanfreq + T_mot + 2/omega_sens, s (0.165312 s)."""
        return 2.0 / self.leanfreq + self.t_mot + 2.0 / self.omega_sens

    @property
    def eposmax(self) -> float:
        """Position-error limit |0.7 k_v velxymax / k_s|, m (12.2174 m)."""
        return abs(0.7 * self.k_v * self.velxymax / self.k_s)

    def wls_iterations_for(self, n_rotors: int) -> int:
        """Return the iteration cap of the SX allocation for ``n_rotors`` (``wls_max_iter`` or 4 per rotor)."""
        return 4 * n_rotors if self.wls_max_iter is None else self.wls_max_iter

    @property
    def acccntrlmax(self) -> float:
        """Feedback acceleration limit, m/s^2 (9 m/s^2)."""
        return self.acc_cntrl_factor * self.accxymax

    # ------------------------------------------------------------------ validation / IO
    def __post_init__(self):
        """Validate every field (one InputError naming the field)."""

        def fail(name, msg):
            raise InputError(f"controller parameter {name}: {msg}")

        for f in dataclasses.fields(self):
            name, val = f.name, getattr(self, f.name)
            if name in ("w_v", "w_u", "u_trim", "wls_max_iter", "wls_warm_start", "wls_early_exit"):
                continue
            if isinstance(val, bool) or not isinstance(val, int | float) or not math.isfinite(val):
                fail(name, f"must be a finite number, got {val!r}")
            if val < 0 or (val == 0 and name not in ("dwz_max", "gamma_cut", "wls_lambda_tol", "u_d")):
                fail(name, f"must be positive, got {val!r}")
        for name in ("wls_warm_start", "wls_early_exit"):
            if not isinstance(getattr(self, name), bool):
                fail(name, f"must be true or false, got {getattr(self, name)!r}")
        it = self.wls_max_iter
        if it is not None and (isinstance(it, bool) or not isinstance(it, int) or it < 1):
            fail("wls_max_iter", f"must be an integer >= 1 or None, got {it!r}")
        if not 0 <= self.u_min < self.u_max <= 1:
            fail("u_min/u_max", f"need 0 <= u_min < u_max <= 1, got {self.u_min}, {self.u_max}")
        if not self.u_min <= self.u_d <= self.u_max:
            fail("u_d", f"must lie in [u_min, u_max], got {self.u_d}")
        if self.gamma_cut >= 1:
            fail("gamma_cut", f"must be < 1, got {self.gamma_cut}")
        if self.leanmax > math.pi:
            fail("leanmax", f"must be <= pi, got {self.leanmax}")
        object.__setattr__(self, "w_v", self._vector("w_v", self.w_v, nonneg=True))
        if len(self.w_v) != 4:
            fail("w_v", f"needs 4 entries, got {len(self.w_v)}")
        object.__setattr__(self, "w_u", self._scalar_or_vector("w_u", self.w_u))
        if self.u_trim is not None:
            object.__setattr__(self, "u_trim", self._scalar_or_vector("u_trim", self.u_trim))
            ut = self.u_trim if isinstance(self.u_trim, tuple) else (self.u_trim,)
            if any(v > 1 for v in ut):
                fail("u_trim", "must be <= 1")

    @classmethod
    def _scalar_or_vector(cls, name, value):
        if isinstance(value, tuple | list):
            return cls._vector(name, value, nonneg=False)
        return cls._vector(name, (value,), nonneg=False)[0]

    @staticmethod
    def _vector(name, values, nonneg):
        out = []
        for v in values:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise InputError(f"controller parameter {name}: entries must be finite numbers, got {v!r}")
            if v < 0 or (v == 0 and not nonneg):
                raise InputError(f"controller parameter {name}: entries must be positive, got {v!r}")
            out.append(float(v))
        if not out:
            raise InputError(f"controller parameter {name}: must not be empty")
        return tuple(out)

    @classmethod
    def from_toml(cls, path: str | Path, **overrides) -> ControllerParams:
        """Load parameters from a TOML file (keys = field names), then apply keyword overrides.

        Parameters
        ----------
        path : str or Path
            File with top-level keys or a ``[controller]`` table. Unknown keys are an error.
        **overrides
            Field values that take precedence over the file.

        Returns
        -------
        ControllerParams
            The validated parameters.

        Raises
        ------
        InputError
            Unreadable/malformed file, unknown key or invalid value (one line).
        """
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise InputError(f"controller file {path}: no such file") from None
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
            raise InputError(f"controller file {path}: cannot read: {exc}") from None
        if "controller" in data:
            if set(data) != {"controller"} or not isinstance(data["controller"], dict):
                raise InputError(f"controller file {path}: use either top-level keys or one [controller] table")
            data = data["controller"]
        return cls.from_dict({**data, **overrides}, source=str(path))

    @classmethod
    def from_dict(cls, data: dict, source: str = "<dict>") -> ControllerParams:
        """Build from a plain dict (lists become tuples); unknown keys raise InputError.

        Parameters
        ----------
        data : dict
            Field names to values (units of the fields, see the class docstring).
        source : str
            Name of the origin of ``data`` in error messages (e.g. the file path).

        Returns
        -------
        ControllerParams
            The validated parameters.
        """
        names = {f.name for f in dataclasses.fields(cls)}
        for key in data:
            if key not in names:
                raise InputError(f"controller parameters {source}: unknown key {key!r}")
        clean = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
        return cls(**clean)

    def to_dict(self) -> dict:
        """Plain-Python representation for meta.json files."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}
