"""Relaxed-hover equilibria for any failure set (periodic in NED, constant in the body frame).

A relaxed hover (Mueller & D'Andrea 2014; paper section 1.1) is a motion in which body rates,
body velocity and rotor speeds are constant, the body spins with ``Omega_b = lambda * n_b``
about a unit axis ``n_b`` (FRD) that stays vertical and points up (``n_z < 0``), and the thrust
component along ``n_b`` carries the weight. ``lambda = 0`` is the static hover.

Unknowns ``z = [n_b (3), lambda (rad/s), w_j (rad/s, working rotors), V_b (3, m/s)]`` and
equations (SI units; the returned ``residual`` is the max abs over them)::

    I^-1 (Q_b(Omega, w) - Omega x I Omega) = 0          rad/s^2  (Eq. 1 with Omega_dot = 0)
    F_b(w)/m - g n_b - lambda n_b x V_b   = 0          m/s^2    (Eq. 2 with V_dot = 0)
    n_b . V_b                              = 0          m/s      (no vertical velocity)
    n_b . n_b - 1                          = 0          -
    k_I w_I^2 - R k_J w_J^2                = 0          N        (optional thrust ratios)

``Q_b`` and ``F_b`` are the plant's rotor wrench (:func:`relaxhover.plant.body_wrench`) with
constant rotor speeds (no rotor-acceleration reaction) and failed rotors at ``w = 0``. The
horizontal component of the force equation is the centripetal balance of the small circle the
CG flies in. With ``m`` working rotors and ``r`` ratio constraints the system has ``7 + m``
unknowns and ``8 + r`` equations: square for ``m - 1 = r`` (a quadrotor with three failed
rotors), solved by Newton's method from a grid of starts; otherwise the family is searched with
IPOPT for the member that minimises the objective (``min-power``: aerodynamic power
``sum d w^3``; ``min-spin``: ``lambda^2``), also from several starts. The duty cycle of every
rotor follows from the motor steady state (Eq. 7 with ``w_dot = 0``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .errors import InputError
from .frames import quat_from_dcm_np
from .io import load_npz, save_npz, to_jsonable
from .plant import StateLayout, body_wrench, gyro_factor, steady_duty
from .vehicle import Vehicle

__all__ = [
    "OBJECTIVES",
    "Equilibrium",
    "solve_equilibrium",
    "solve_all",
    "failure_sets",
    "parse_thrust_ratio",
    "clear_problem_cache",
]

OBJECTIVES = ("min-power", "min-spin")
_RESIDUAL_TOL = 1e-7  # accepted max |equation| (SI units) of a returned solution
_JSON_KEYS = (
    "vehicle",
    "failed",
    "gyro_sign",
    "objective",
    "exists",
    "feasible",
    "omega_body",
    "spin_rate",
    "thrust_axis_body",
    "tilt_deg",
    "rotor_speed",
    "thrust",
    "duty",
    "power",
    "residual",
)


@dataclass(frozen=True, eq=False)
class Equilibrium:
    """A relaxed-hover equilibrium (or the report that none was found).

    Attributes
    ----------
    vehicle : str
        Vehicle name.
    failed : tuple of int
        1-based motor numbers of the failed rotors (speed 0).
    gyro_sign : str
    objective : str
        Objective that selected the family member (``"none"`` when the system is square).
    exists : bool
        A solution with residual below tolerance, ``n_z < 0`` and ``w >= 0`` was found.
    feasible : bool
        ``exists`` and every working rotor's steady duty lies in [duty_min, duty_max].
    omega_body : (3,) ndarray
        Body rates [p, q, r], rad/s, FRD (``lambda * n_b``).
    spin_rate : float
        ``|Omega_b|``, rad/s.
    thrust_axis_body : (3,) ndarray
        ``n_b``: the unit body-frame axis that stays vertical (up), FRD.
    tilt_deg : float
        Angle between ``n_b`` and the rotor thrust axis ``-z_b``, degrees.
    rotor_speed, thrust, duty : (n,) ndarray
        rad/s, N, dimensionless.
    power : float
        Aerodynamic power ``sum d_i w_i^3``, W.
    residual : float
        Max abs of the equations in SI units (see module docstring); NaN if none found.
    velocity_body : (3,) ndarray
        V_Kb, m/s (horizontal circle of the CG).
    spin_parameter : float
        lambda, rad/s (signed).
    damping : (3,) ndarray
        Gamma used, N m s/rad.
    reason : str
        Why ``exists``/``feasible`` is false (empty otherwise).
    starts : int
        Number of starting points tried.
    agreeing_starts : int
        Number of starts that converged to the returned solution.
    distinct_solutions : int
        Number of distinct valid solutions found.
    """

    vehicle: str
    failed: tuple
    gyro_sign: str
    objective: str
    exists: bool
    feasible: bool
    omega_body: np.ndarray
    spin_rate: float
    thrust_axis_body: np.ndarray
    tilt_deg: float
    rotor_speed: np.ndarray
    thrust: np.ndarray
    duty: np.ndarray
    power: float
    residual: float
    velocity_body: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    spin_parameter: float = math.nan
    damping: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    reason: str = ""
    starts: int = 0
    agreeing_starts: int = 0
    distinct_solutions: int = 0

    def to_json(self) -> dict:
        """Return the CLI's JSON object: exactly the documented keys."""
        d = {k: getattr(self, k) for k in _JSON_KEYS}
        d["failed"] = list(self.failed)
        return to_jsonable(d)

    def to_dict(self) -> dict:
        """All fields as plain Python values."""
        return to_jsonable({k: getattr(self, k) for k in self.__dataclass_fields__})

    def plant_state(self, yaw: float = 0.0) -> np.ndarray:
        """Full plant state on this relaxed hover (spin axis vertical, position at the origin).

        Parameters
        ----------
        yaw : float
            Rotation of the body about the vertical NED axis, rad (the phase of the periodic motion).

        Returns
        -------
        (13+n,) ndarray
            State in the order of :class:`relaxhover.plant.StateLayout`.
        """
        if not self.exists:
            raise InputError("no equilibrium to build a state from")
        n_b = np.asarray(self.thrust_axis_body, dtype=float)
        # R maps body coordinates to NED with R n_b = -e_z (minimal rotation), then a yaw about e_z.
        target = np.array([0.0, 0.0, -1.0])
        r = _rotation_between(n_b, target)
        c, s = math.cos(yaw), math.sin(yaw)
        rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        m_bg = (rz @ r).T
        lay = StateLayout(len(self.rotor_speed))
        x = np.zeros(lay.nx)
        x[lay.velocity_body] = self.velocity_body
        x[lay.omega_body] = self.omega_body
        x[lay.quaternion_bg] = quat_from_dcm_np(m_bg)
        x[lay.rotor_speed] = self.rotor_speed
        return x

    def to_npz(self, path) -> None:
        """Write the equilibrium (arrays + meta.json) atomically."""
        arrays = {
            k: np.asarray(getattr(self, k))
            for k in ("omega_body", "thrust_axis_body", "rotor_speed", "thrust", "duty", "velocity_body", "damping")
        }
        meta = {k: v for k, v in self.to_dict().items() if k not in arrays}
        save_npz(path, arrays, meta)

    @classmethod
    def from_npz(cls, path) -> Equilibrium:
        """Read a file written by :meth:`to_npz`."""
        arrays, meta = load_npz(path)
        meta = dict(meta)
        meta["failed"] = tuple(meta["failed"])
        for k in ("spin_rate", "tilt_deg", "power", "residual", "spin_parameter"):
            meta[k] = math.nan if meta.get(k) is None else float(meta[k])
        return cls(**meta, **{k: np.asarray(v, dtype=float) for k, v in arrays.items()})


def _rotation_between(a, b) -> np.ndarray:
    """Rotation matrix R with R a = b for unit vectors (minimal angle)."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c < -1 + 1e-12:  # antiparallel: rotate by pi about any axis normal to a
        axis = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


def parse_thrust_ratio(text: str, n_rotors: int) -> tuple[int, int, float]:
    """Parse ``"I/J=R"`` (thrust of rotor I = R times thrust of rotor J; 1-based) -> (I, J, R).

    Parameters
    ----------
    text : str
        The ``--thrust-ratio`` value, e.g. ``"1/3=1.0"``.
    n_rotors : int
        Number of rotors of the vehicle (valid motors are 1..n_rotors).

    Returns
    -------
    (int, int, float)
        1-based motors I and J (different) and the positive, finite thrust ratio R (dimensionless).
    """
    try:
        lhs, rhs = str(text).split("=")
        i_txt, j_txt = lhs.split("/")
        i, j, ratio = int(i_txt), int(j_txt), float(rhs)
    except ValueError:
        raise InputError(f"--thrust-ratio: expected I/J=R (e.g. 1/3=1.0), got {text!r}") from None
    for m in (i, j):
        if not 1 <= m <= n_rotors:
            raise InputError(f"--thrust-ratio {text}: unknown motor {m} (the vehicle has motors 1..{n_rotors})")
    if i == j:
        raise InputError(f"--thrust-ratio {text}: I and J must differ")
    if not (ratio > 0 and math.isfinite(ratio)):
        raise InputError(f"--thrust-ratio {text}: R must be a positive number")
    return i, j, ratio


def failure_sets(n_rotors: int, max_failed: int = 3) -> list[tuple[int, ...]]:
    """All failure sets (1-based, sorted) with at most ``max_failed`` failed rotors, at least one left.

    Parameters
    ----------
    n_rotors : int
        Number of rotors of the vehicle.
    max_failed : int, default 3
        Largest number of failed rotors (capped at ``n_rotors - 1``).

    Returns
    -------
    list of tuple of int
        The failure sets by size (the empty, healthy set first), each in ``itertools.combinations`` order.
    """
    from itertools import combinations

    out = []
    for k in range(0, min(max_failed, n_rotors - 1) + 1):
        out.extend(tuple(c) for c in combinations(range(1, n_rotors + 1), k))
    return out


class _Problem:
    """Symbolic equations and cached solvers for one (vehicle, failure set, gyro sign, ratio pattern)."""

    def __init__(self, vehicle: Vehicle, failed, gyro_sign, ratio_pairs):
        self.vehicle = vehicle
        n = vehicle.n_rotors
        self.work = [i for i in range(n) if i + 1 not in failed]
        m = len(self.work)
        self.m = m
        self.ratio_pairs = list(ratio_pairs)  # (I, J) 0-based
        veh0 = vehicle.with_damping(0.0)
        r = vehicle.rotors
        k = r.thrust_coefficient
        self.w_ref = math.sqrt(vehicle.mass * vehicle.gravity / (float(np.mean(k[self.work])) * m))
        z = ca.SX.sym("z", 7 + m)  # scaled: n(3), lam, w/w_ref (m), V (3)
        p = ca.SX.sym("p", 3 + len(self.ratio_pairs))  # Gamma (3), ratios
        nb, lam, ws, v = z[0:3], z[3], z[4 : 4 + m], z[4 + m : 7 + m]
        w_all = [0] * n
        for a, i in enumerate(self.work):
            w_all[i] = ws[a] * self.w_ref
        w = ca.vertcat(*w_all)
        om = lam * nb
        force, moment = body_wrench(veh0, om, w, ca.DM.zeros(n), gyro_sign)
        moment = moment - p[0:3] * om
        inertia = ca.DM(vehicle.inertia)
        e_rot = ca.solve(inertia, moment - ca.cross(om, ca.mtimes(inertia, om)))
        e_tr = force / vehicle.mass - vehicle.gravity * nb - lam * ca.cross(nb, v)
        eqs = [e_rot, e_tr, ca.dot(nb, v), ca.dot(nb, nb) - 1]
        for c, (i, j) in enumerate(self.ratio_pairs):
            eqs.append(k[i] * w[i] ** 2 - p[3 + c] * k[j] * w[j] ** 2)
        self.g_expr = ca.vertcat(*eqs)
        self.z, self.p = z, p
        self.n_eq = self.g_expr.shape[0]
        self.residual_fn = ca.Function("res", [z, p], [self.g_expr])
        d = r.drag_coefficient
        self.power_expr = sum(d[i] * (ws[a] * self.w_ref) ** 3 for a, i in enumerate(self.work))
        self.p_ref = float(np.sum(d[self.work] * self.w_ref**3))
        self.power_fn = ca.Function("power", [z], [self.power_expr])
        self._newton = None
        self._nlp = {}

    @property
    def square(self) -> bool:
        return self.n_eq == 7 + self.m

    def newton(self, n_starts):
        if self._newton is None or self._newton[0] != n_starts:
            g = ca.Function("g", [self.z, self.p], [self.g_expr])
            rf = ca.rootfinder("relaxed_hover", "newton", g, {"error_on_fail": False, "max_iter": 60, "abstol": 1e-13})
            self._newton = (n_starts, rf.map(n_starts))
        return self._newton[1]

    def nlp(self, objective):
        if objective not in self._nlp:
            v = self.z[4 + self.m :]
            if objective == "min-power":
                f = self.power_expr / self.p_ref
            else:
                f = (self.z[3] / 10.0) ** 2
            f = f + 1e-8 * ca.dot(v, v)  # selects V = 0 when lambda = 0 (V undetermined there)
            opts = {
                "ipopt": {"print_level": 0, "tol": 1e-10, "constr_viol_tol": 1e-11, "max_iter": 100, "sb": "yes"},
                "print_time": False,
                "error_on_fail": False,
            }
            self._nlp[objective] = ca.nlpsol(
                "relaxed_hover", "ipopt", {"x": self.z, "p": self.p, "f": f, "g": self.g_expr}, opts
            )
        return self._nlp[objective]

    def starts(self, damping, dense: bool, newton: bool = True) -> np.ndarray:
        """Return the starting points (columns): tilted axes, spin rates, equal rotor speeds.

        The sparse set uses the spin direction of the yaw-balance estimate (drag torque of the
        working rotors against the yaw damping, weight shared equally); the dense set tries
        both spin directions over a wider grid of tilts, azimuths and rates.
        """
        veh = self.vehicle
        r = veh.rotors
        mg = veh.mass * veh.gravity
        gz = max(float(damping[2]), 1e-5)
        yaw = -sum(r.spin[i] * r.drag_coefficient[i] / r.thrust_coefficient[i] for i in self.work) * mg / self.m
        lam_est = -yaw / gz  # r = lam * n_z with n_z ~ -1
        if dense:
            tilts, azis = [0.0, 10.0, 20.0, 35.0, 50.0, 65.0], np.arange(8) * 45.0
            mags = sorted({*(np.array([0.3, 1.0, 3.0]) * abs(lam_est)).tolist(), 5.0, 20.0, 60.0, 150.0})
            lams = [sg * mg_ for mg_ in mags for sg in (1.0, -1.0)]
        else:
            # Newton is cheap per start; IPOPT starts are few (each costs a full NLP solve)
            tilts, azis = ([0.0, 15.0, 30.0] if newton else [0.0, 15.0]), np.arange(4) * 90.0 + 45.0
            if abs(lam_est) > 1.0:
                lams = [lam_est, 2.0 * lam_est] if newton else [lam_est]
            else:  # no dominant yaw torque: both spin directions and the static hover
                lams = [0.0, 20.0, -20.0] if newton else [0.0, 20.0]
        cols = []
        for tilt in tilts:
            for azi in azis if tilt > 0 else [0.0]:
                t, a = math.radians(tilt), math.radians(azi)
                nb = np.array([math.sin(t) * math.cos(a), math.sin(t) * math.sin(a), -math.cos(t)])
                ws = math.sqrt(1.0 / max(math.cos(t), 0.2))
                for lam in lams:
                    cols.append(np.concatenate([nb, [lam], np.full(self.m, ws), np.zeros(3)]))
        return np.array(cols).T


_CACHE: dict = {}


def clear_problem_cache() -> None:
    """Forget the compiled equilibrium problems (they are cached per vehicle, failure set and gyro sign)."""
    _CACHE.clear()


def _problem(vehicle, failed, gyro_sign, ratio_pairs) -> _Problem:
    key = (
        json.dumps({k: v for k, v in vehicle.to_dict().items() if k not in ("rotational_damping", "source")}),
        tuple(failed),
        gyro_sign,
        tuple(ratio_pairs),
    )
    if key not in _CACHE:
        if len(_CACHE) > 64:
            _CACHE.clear()
        _CACHE[key] = _Problem(vehicle, failed, gyro_sign, ratio_pairs)
    return _CACHE[key]


def solve_equilibrium(
    vehicle: Vehicle,
    failed=(),
    gyro_sign: str = "physical",
    objective: str = "min-power",
    thrust_ratios=(),
    damping=None,
    dense_starts: bool | None = None,
) -> Equilibrium:
    """Relaxed-hover equilibrium of ``vehicle`` with the rotors ``failed`` stopped.

    Parameters
    ----------
    vehicle : Vehicle
        Vehicle parameters.
    failed : iterable of int
        1-based motor numbers of failed rotors (empty: healthy vehicle).
    gyro_sign : {"physical", "paper"}
        Sign of the rotor gyroscopic moment (docs/model.md §M4).
    objective : {"min-power", "min-spin"}
        Selects the member of a family of equilibria (ignored when the system is square).
    thrust_ratios : iterable of (I, J, R)
        Pin the family: thrust of rotor I = R * thrust of rotor J (1-based, both working).
    damping : float or 3 floats, optional
        Rotational damping Gamma override, N m s/rad.
    dense_starts : bool, optional
        True: only the dense grid of starting points; False: only the sparse one; None (default):
        the sparse grid first and the dense grid if no valid solution was found.

    Returns
    -------
    Equilibrium
        ``exists=False`` with a reason if no valid solution is found; ``feasible=False``
        if a working rotor's steady duty is outside the motor range.

    Raises
    ------
    InputError
        Unknown/duplicate motor, all rotors failed, bad thrust ratio, unknown objective or
        more ratio constraints than the family has free parameters.
    """
    gyro_factor(gyro_sign)
    if objective not in OBJECTIVES:
        raise InputError(f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
    n = vehicle.n_rotors
    failed = tuple(int(f) for f in failed)
    for f_ in failed:
        if not 1 <= f_ <= n:
            raise InputError(f"unknown motor {f_} (the vehicle has motors 1..{n})")
    if len(set(failed)) != len(failed):
        raise InputError(f"duplicate motor in failure set {list(failed)}")
    failed = tuple(sorted(failed))
    if len(failed) >= n:
        raise InputError("all rotors failed: no equilibrium can exist")
    if damping is not None:
        vehicle = vehicle.with_damping(damping)
    ratios = []
    for tr in thrust_ratios:
        i, j, ratio = parse_thrust_ratio(tr, n) if isinstance(tr, str) else (int(tr[0]), int(tr[1]), float(tr[2]))
        if not (ratio > 0 and math.isfinite(ratio)):
            raise InputError(f"thrust ratio {i}/{j}: R must be a positive number, got {ratio}")
        for mm in (i, j):
            if mm in failed:
                raise InputError(f"thrust ratio {i}/{j}={ratio:g}: motor {mm} has failed")
            if not 1 <= mm <= n:
                raise InputError(f"thrust ratio {i}/{j}: unknown motor {mm}")
        ratios.append((i - 1, j - 1, ratio))
    prob = _problem(vehicle, failed, gyro_sign, [(i, j) for i, j, _ in ratios])
    if prob.n_eq > 7 + prob.m:
        raise InputError(
            f"{len(ratios)} thrust-ratio constraints over-determine the equilibrium with {prob.m} working rotors "
            f"(at most {prob.m - 1})"
        )
    gamma = np.asarray(vehicle.rotational_damping, dtype=float)
    pval = np.concatenate([gamma, [r for _, _, r in ratios]])
    square = prob.square
    levels = [True] if dense_starts else ([False] if dense_starts is False else [False, True])
    n_starts = 0
    for dense in levels:
        z0 = prob.starts(gamma, dense, newton=square)
        for c in range(z0.shape[1]):  # consistent V for each start: V = (a x Omega)/|Omega|^2
            z0[:, c] = _start_velocity(prob, z0[:, c], pval)
        n_starts += z0.shape[1]
        candidates = _run_starts(prob, z0, pval, objective if not square else None)
        if _valid(prob, candidates, pval):
            break
    used_objective = "none" if square else objective
    return _select(vehicle, prob, failed, gyro_sign, used_objective, objective, candidates, pval, n_starts)


def _run_starts(prob: _Problem, z0, pval, objective):
    """Newton (square system) or IPOPT (family, ``objective``) from every column of ``z0``."""
    n_starts = z0.shape[1]
    if objective is None:
        sols = np.array(prob.newton(n_starts)(z0, pval))
        return [sols[:, c] for c in range(n_starts)]
    solver = prob.nlp(objective)
    lbx = np.full(7 + prob.m, -np.inf)
    ubx = np.full(7 + prob.m, np.inf)
    lbx[0:3], ubx[0:3] = -1.0, 1.0
    ubx[2] = 0.0
    lbx[4 : 4 + prob.m] = 0.0
    out = []
    for c in range(n_starts):
        sol = solver(x0=z0[:, c], p=pval, lbx=lbx, ubx=ubx, lbg=0, ubg=0)
        if solver.stats()["success"]:  # IPOPT return status checked; failures are dropped
            out.append(np.array(sol["x"]).ravel())
    return out


def _valid(prob: _Problem, candidates, pval) -> list:
    """(z, residual) of candidates with finite values, residual < tol, n_z < 0 and w >= 0."""
    valid = []
    for z in candidates:
        if not np.all(np.isfinite(z)):
            continue
        res = float(np.max(np.abs(np.array(prob.residual_fn(z, pval)).ravel())))
        if res > _RESIDUAL_TOL or z[2] >= -1e-9 or np.any(z[4 : 4 + prob.m] < -1e-12):
            continue
        valid.append((z, res))
    return valid


def _start_velocity(prob: _Problem, z, pval) -> np.ndarray:
    z = z.copy()
    z[4 + prob.m :] = 0.0
    res = np.array(prob.residual_fn(z, pval)).ravel()
    a = res[3:6]  # F/m - g n with V = 0
    om = z[3] * z[0:3]
    nrm2 = float(om @ om)
    if nrm2 > 1e-9:
        z[4 + prob.m :] = np.cross(a, om) / nrm2
    return z


def _select(vehicle, prob, failed, gyro_sign, used_objective, objective, candidates, pval, n_starts):
    r = vehicle.rotors
    valid = _valid(prob, candidates, pval)
    n = vehicle.n_rotors
    empty = dict(
        vehicle=vehicle.name,
        failed=failed,
        gyro_sign=gyro_sign,
        objective=used_objective,
        damping=np.asarray(vehicle.rotational_damping, float),
        starts=n_starts,
    )
    if not valid:
        how = "Newton" if used_objective == "none" else "IPOPT"
        return Equilibrium(
            **empty,
            exists=False,
            feasible=False,
            omega_body=np.full(3, np.nan),
            spin_rate=math.nan,
            thrust_axis_body=np.full(3, np.nan),
            tilt_deg=math.nan,
            rotor_speed=np.full(n, np.nan),
            thrust=np.full(n, np.nan),
            duty=np.full(n, np.nan),
            power=math.nan,
            residual=math.nan,
            reason=f"no relaxed hover found: {how} converged from none of {n_starts} starts to a solution with "
            f"residual < {_RESIDUAL_TOL:g}, thrust axis up and rotor speeds >= 0",
        )

    def score(item):
        z = item[0]
        if used_objective == "min-spin":
            return abs(z[3])
        return float(prob.power_fn(z))

    valid.sort(key=score)
    best, res = valid[0]
    # distinct solutions and how many starts reached the best
    distinct: list[np.ndarray] = []
    agree = 0
    for z, _ in valid:
        if np.max(np.abs(z - best)) < 1e-6:
            agree += 1
        if not any(np.max(np.abs(z - d)) < 1e-6 for d in distinct):
            distinct.append(z)
    m = prob.m
    nb = best[0:3] / np.linalg.norm(best[0:3])
    lam = float(best[3])
    w = np.zeros(n)
    w[prob.work] = np.maximum(best[4 : 4 + m], 0.0) * prob.w_ref
    thrust = r.thrust_coefficient * w**2
    duty = steady_duty(vehicle, w)
    duty[[i for i in range(n) if i not in prob.work]] = 0.0
    mot = vehicle.motor
    dw = duty[prob.work]
    feasible = bool(np.all(dw >= mot.duty_min - 1e-12) and np.all(dw <= mot.duty_max + 1e-12))
    reason = ""
    if not feasible:
        reason = (
            f"steady duty {np.round(dw, 4).tolist()} of rotors {[i + 1 for i in prob.work]} outside "
            f"[{mot.duty_min:g}, {mot.duty_max:g}]"
        )
    return Equilibrium(
        **empty,
        exists=True,
        feasible=feasible,
        omega_body=lam * nb,
        spin_rate=abs(lam),
        thrust_axis_body=nb,
        tilt_deg=math.degrees(math.acos(min(1.0, max(-1.0, -nb[2])))),
        rotor_speed=w,
        thrust=thrust,
        duty=duty,
        power=float(np.sum(r.drag_coefficient * w**3)),
        residual=res,
        velocity_body=best[4 + m :].copy(),
        spin_parameter=lam,
        reason=reason,
        agreeing_starts=agree,
        distinct_solutions=len(distinct),
    )


def solve_all(vehicle: Vehicle, gyro_sign="physical", objective="min-power", damping=None, max_failed=3):
    """Equilibria of every failure set with up to ``max_failed`` failed rotors (healthy set first).

    Parameters
    ----------
    vehicle : Vehicle
        Vehicle parameters.
    gyro_sign : {"physical", "paper"}, default "physical"
        Sign of the rotor gyroscopic moment (docs/model.md §M4).
    objective : {"min-power", "min-spin"}, default "min-power"
        Member of a family of equilibria (:func:`solve_equilibrium`).
    damping : float or 3 floats, optional
        Rotational damping Gamma override, N m s/rad.
    max_failed : int, default 3
        Largest number of failed rotors (:func:`failure_sets`).

    Returns
    -------
    list of Equilibrium
        One per failure set, in the order of :func:`failure_sets`.
    """
    return [
        solve_equilibrium(vehicle, failed=fs, gyro_sign=gyro_sign, objective=objective, damping=damping)
        for fs in failure_sets(vehicle.n_rotors, max_failed)
    ]
