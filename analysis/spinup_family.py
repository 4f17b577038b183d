"""The one-rotor steady-spin family, its fold and stability, its basins, and the yaw rate reachable from rest.

With one working rotor ``j`` the body rates ``Omega_b = (p, q, r)`` (FRD, rad/s) and the rotor speed
``w`` (rad/s) form a closed subsystem ``x = (p, q, r, w)`` with the duty ``u`` as input
(:func:`relaxhover.plant.rotational_dynamics`: none of it depends on attitude, velocity or position)::

    I Omega_dot = M_T(w) - s d w^2 e_z - s J w_dot e_z + sigma Omega x (s J w e_z) - Gamma Omega
                  - Omega x I Omega                                         (paper Eq. 9)
    J w_dot     = (K_T / R)(u V - K_T w) - d w^2                            (paper Eq. 7)

with ``M_T`` the rotor's thrust moment about the CG, ``s`` its spin sense and ``sigma`` the gyro factor
(-1 physical, +1 paper). A **steady spin** holds ``Omega_dot = 0`` and ``w_dot = 0`` at the constant
duty ``u = u_s(w)`` (:func:`relaxhover.plant.steady_duty`): three equations in four unknowns, a curve. The
relaxed hover of :func:`relaxhover.equilibrium.solve_equilibrium` is the member whose thrust carries the
weight. At constant duty the Jacobian of the subsystem is block triangular (``w_dot`` does not depend on
``Omega``), so its eigenvalues are those of ``dOmega_dot/dOmega`` and the motor pole ``dw_dot/dw < 0``; a
**fold** of the curve in ``w`` (hence in duty) is where ``dOmega_dot/dOmega`` is singular.

* :func:`steady_spin_family`: pseudo-arclength continuation of the curve from the relaxed hover, down in
  duty through the fold and along the branch beyond it, and up to ``duty_max``; the eigenvalues at every
  point; the fold refined by Newton's method on ``[G = 0, det(dG/dOmega) = 0]``.
* :func:`spin_basins`: which initial rates ``(p0, q0, r0)`` (rotor at the steady speed) converge to a stable
  point of the family under its constant duty: one CasADi ``fold`` over time, ``map`` over the grid.
* :func:`reachable_yaw`: a bounded beam search from rest (hover rotor speed, zero rates) over piecewise-
  constant duty levels: the most negative yaw rate found against time, optionally with ``|p|, |q|``
  bounded. A beam search is a lower bound on what is reachable, not a proof of what is not.
* :func:`evidence_section`: all three, plots and a markdown summary, for reports and
  ``relaxhover spinup-evidence``.

The physics is described in ``docs/ocp-from-hover.md``.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import casadi as ca
import numpy as np

from relaxhover.equilibrium import solve_equilibrium
from relaxhover.errors import InputError, SolverError
from relaxhover.io import load_npz, save_npz
from relaxhover.jit import rk4_interval
from relaxhover.plant import gyro_factor, rotational_dynamics, steady_duty
from relaxhover.vehicle import Vehicle, load_vehicle

__all__ = [
    "RateSubsystem",
    "SpinFamily",
    "SpinBasins",
    "ReachableYaw",
    "rate_subsystem",
    "steady_spin_family",
    "spin_basins",
    "reachable_yaw",
    "evidence_section",
]

#: Accepted max ``|Omega_dot|`` (rad/s^2) of a point on the family.
FAMILY_TOL = 1e-9


@dataclasses.dataclass(frozen=True, eq=False)
class RateSubsystem:
    """The closed rates subsystem ``x = (p, q, r, w_j)`` of one working rotor (module docstring).

    Attributes
    ----------
    vehicle : Vehicle
        With the damping applied.
    failed : tuple of int
        1-based failed motors (stopped, duty 0).
    working : int
        0-based index of the working rotor.
    gyro_sign : str
    f : casadi.Function
        ``f(x[4], u) -> x_dot``: rad/s^2 for the rates, rad/s^2 for ``w``.
    residual : casadi.Function
        ``G(x[4]) -> Omega_dot`` at the steady duty of ``w`` (the steady-spin equations).
    """

    vehicle: Vehicle
    failed: tuple
    working: int
    gyro_sign: str
    f: ca.Function
    residual: ca.Function

    def duty(self, w):
        """Steady duty of rotor speed ``w`` (rad/s)."""
        n = self.vehicle.n_rotors
        return float(steady_duty(self.vehicle, np.full(n, float(w)))[self.working])

    def speed(self, duty: float) -> float:
        """Steady rotor speed (rad/s) of ``duty`` (inverse of :meth:`duty`)."""
        m, d = self.vehicle.motor, float(self.vehicle.rotors.drag_coefficient[self.working])
        a, b, c = m.resistance * d / m.torque_constant, m.torque_constant, -float(duty) * m.battery_voltage
        return (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a) if a > 0 else -c / b

    def step(self, dt: float, substeps: int) -> ca.Function:
        """``F(x[4], u) -> x`` after ``dt`` s of RK4 (``substeps`` steps, duty held)."""
        x, u = ca.SX.sym("x", 4), ca.SX.sym("u")
        return ca.Function("rate_step", [x, u], [rk4_interval(lambda a, b: self.f(a, b), x, u, dt, substeps)])


def rate_subsystem(vehicle="minnie", failed=(2, 3, 4), gyro_sign="physical", damping=None) -> RateSubsystem:
    """Build :class:`RateSubsystem` for a vehicle with exactly one working rotor.

    Parameters
    ----------
    vehicle : Vehicle or str
    failed : tuple of int
        1-based failed motors; all but one rotor.
    gyro_sign : {"physical", "paper"}
    damping : float or 3 floats, optional
        Gamma override, N m s/rad.
    """
    veh = load_vehicle(vehicle)
    if damping is not None:
        veh = veh.with_damping(damping)
    n = veh.n_rotors
    failed = tuple(sorted(int(f) for f in failed))
    if any(not 1 <= f <= n for f in failed) or len(set(failed)) != len(failed):
        raise InputError(f"failed motors must be distinct numbers in 1..{n}, got {failed}")
    working = [i for i in range(n) if i + 1 not in failed]
    if len(working) != 1:
        raise InputError(f"the steady-spin family needs exactly one working rotor of {n}, got failed={failed}")
    j = working[0]
    sigma = gyro_factor(gyro_sign)
    x, u = ca.SX.sym("x", 4), ca.SX.sym("u")
    w = ca.vertcat(*[x[3] if i == j else 0 for i in range(n)])
    uu = ca.vertcat(*[u if i == j else 0 for i in range(n)])
    om_dot, w_dot, _ = rotational_dynamics(veh, x[:3], w, uu, sigma=sigma)
    f = ca.Function("rates", [x, u], [ca.vertcat(om_dot, w_dot[j])], ["x", "u"], ["xdot"])
    us = steady_duty(veh, ca.repmat(x[3], n, 1))[j]
    g = ca.Function("steady", [x], [f(x, us)[:3]])
    return RateSubsystem(veh, failed, j, gyro_sign, f, g)


# --------------------------------------------------------------------------------------------------------
# the family


@dataclasses.dataclass
class SpinFamily:
    """Result of :func:`steady_spin_family`, points ordered along the curve.

    Attributes
    ----------
    x : (N, 4) ndarray
        ``(p, q, r, w)`` of each point, rad/s (FRD body rates, rotor speed).
    duty : (N,) ndarray
        Steady duty of each point.
    eig : (N, 4) complex ndarray
        Eigenvalues of the subsystem Jacobian at constant duty, 1/s, sorted by real part (largest first).
    residual : (N,) ndarray
        ``max |Omega_dot|`` at each point, rad/s^2.
    branch : (N,) int ndarray
        0: the branch through the relaxed hover (continued both ways in duty); 1: the branch through rest
        (``Omega = 0`` at ``w = 0``), continued up in duty.
    fold : (4,) ndarray
        ``(p, q, r, w)`` of the refined fold (NaN if none found); ``fold_duty`` its duty.
    target_index : int
        Index of the relaxed hover.
    meta : dict
    vehicle : Vehicle, optional
        The vehicle (with damping) it was computed for; not stored in the npz (reloaded by name).
    """

    x: np.ndarray
    duty: np.ndarray
    eig: np.ndarray
    residual: np.ndarray
    branch: np.ndarray
    fold: np.ndarray
    fold_duty: float
    target_index: int
    meta: dict
    vehicle: Vehicle | None = None

    @property
    def stable(self) -> np.ndarray:
        """Largest real part of the eigenvalues < 0."""
        return self.eig.real.max(axis=1) < 0

    def at_duty(self, duty: float) -> np.ndarray:
        """Return the stable member ``(p, q, r, w)`` with steady duty ``duty`` on the stable branch through the target.

        Interpolated between stored members, then corrected by Newton's method on the body rates at the
        exact steady rotor speed of ``duty`` (``max |Omega_dot| < FAMILY_TOL``). Raises InputError if
        ``duty`` is outside that branch, SolverError if the correction fails.
        """
        lo, hi = self.stable_branch()
        d, xs = self.duty[lo : hi + 1], self.x[lo : hi + 1]
        order = np.argsort(d)
        if not d.min() <= duty <= d.max():
            raise InputError(f"duty {duty} is outside the stable branch [{d.min():.4f}, {d.max():.4f}]")
        z = np.array([np.interp(duty, d[order], xs[order, k]) for k in range(4)])
        sub = self.subsystem()
        z[3] = sub.speed(duty)
        zs = ca.SX.sym("z", 4)
        gj = ca.Function("steady_jac", [zs], [ca.jacobian(sub.residual(zs), zs[:3])])
        for _ in range(30):
            r = np.asarray(sub.residual(z), float).ravel()
            if np.max(np.abs(r)) < FAMILY_TOL:
                return z
            z[:3] -= np.linalg.solve(np.asarray(gj(z), float), r)
        raise SolverError(f"the family member at duty {duty} did not converge (Newton on the body rates)")

    def subsystem(self) -> RateSubsystem:
        """Return the :class:`RateSubsystem` of this family (vehicle by name if not attached)."""
        m = self.meta
        return rate_subsystem(self.vehicle if self.vehicle is not None else m["vehicle"], m["failed"],
                              m["gyro_sign"], m["damping"])  # fmt: skip

    def stability_limit(self):
        """``(x, duty)`` where the stable branch through the relaxed hover loses stability (None if never).

        Linear interpolation of the largest eigenvalue real part between the last stable and the first
        unstable member below the relaxed hover along the curve.
        """
        lo, _ = self.stable_branch()
        if lo == 0:
            return None
        a, b = self.eig.real.max(axis=1)[[lo, lo - 1]]
        s = a / (a - b)
        x = self.x[lo] + s * (self.x[lo - 1] - self.x[lo])
        return x, float(self.duty[lo] + s * (self.duty[lo - 1] - self.duty[lo]))

    def stable_branch(self) -> tuple[int, int]:
        """First and last index of the connected stable run that contains the relaxed hover."""
        s, k = self.stable & (self.branch == 0), self.target_index
        lo = hi = k
        while lo > 0 and s[lo - 1]:
            lo -= 1
        while hi < len(s) - 1 and s[hi + 1]:
            hi += 1
        return lo, hi

    def to_npz(self, path):
        """Write ``path`` (.npz) and its ``.meta.json`` atomically."""
        return save_npz(
            path,
            {
                "x": self.x,
                "duty": self.duty,
                "eig_re": self.eig.real,
                "eig_im": self.eig.imag,
                "residual": self.residual,
                "branch": self.branch,
                "fold": self.fold,
                "fold_duty": self.fold_duty,
                "target_index": self.target_index,
            },
            self.meta,
        )

    @classmethod
    def from_npz(cls, path) -> SpinFamily:
        """Read a file written by :meth:`to_npz`."""
        a, meta = load_npz(path)
        return cls(
            a["x"],
            a["duty"],
            a["eig_re"] + 1j * a["eig_im"],
            a["residual"],
            a["branch"],
            a["fold"],
            float(a["fold_duty"]),
            int(a["target_index"]),
            meta,
        )


def _newton(fun, jac, z, tol, max_iter=30):
    for _ in range(max_iter):
        r = np.asarray(fun(z), float).ravel()
        if np.max(np.abs(r)) < tol:
            return z, True
        z = z - np.linalg.solve(np.asarray(jac(z), float), r)
        if not np.all(np.isfinite(z)):
            break
    r = np.asarray(fun(z), float).ravel()
    return z, bool(np.all(np.isfinite(r)) and np.max(np.abs(r)) < tol)


def _sorted_eig(a):
    e = np.linalg.eigvals(a)
    return e[np.lexsort((-e.imag, -e.real))]


def _continue(sub, z0, direction, scale, ds, n_max, w_max, omega_max):
    """Pseudo-arclength branch from ``z0`` (scaled steps ``ds``), first tangent with ``sign(dw) = direction``."""
    zs = ca.SX.sym("z", 4)
    g = sub.residual(zs)
    gfun = ca.Function("steady_eq_jac", [zs], [g, ca.jacobian(g, zs)])
    pts = [np.asarray(z0, float)]
    t_prev = None
    z = pts[0]
    while len(pts) < n_max:
        jz = np.asarray(gfun(z)[1], float) * scale  # d G / d (z / scale)
        t = np.linalg.svd(jz)[2][-1]
        if t_prev is None:
            t = t if t[3] * direction > 0 else -t
        elif t @ t_prev < 0:
            t = -t
        h = ds
        for _ in range(8):
            zp = z + h * t * scale
            zn, ok = zp.copy(), False
            for _ in range(20):  # Newton on [G(z) = 0, t . (z - zp) / scale = 0]
                gv, jv = (np.asarray(v, float) for v in gfun(zn))
                res = np.r_[gv.ravel(), t @ ((zn - zp) / scale)]
                if np.max(np.abs(res)) < FAMILY_TOL * 0.1:
                    ok = True
                    break
                zn = zn - np.linalg.solve(np.vstack([jv, t / scale]), res)
                if not np.all(np.isfinite(zn)):
                    break
            if ok and np.linalg.norm((zn - z) / scale) < 2 * h:
                break
            h /= 2
        else:
            break
        z, t_prev = zn, t
        pts.append(z)
        if z[3] <= 0 or z[3] > w_max or np.linalg.norm(z[:3]) > omega_max:
            break
    return pts


def steady_spin_family(
    vehicle="minnie", failed=(2, 3, 4), gyro_sign="physical", damping=None, step=0.5, max_points=400, omega_max=400.0
) -> SpinFamily:
    """Continue the one-rotor steady spins (module docstring) from the relaxed hover and from rest.

    Two branches: the one through the relaxed hover, continued down in duty (through its fold) and up to
    ``duty_max``; and the one through rest (``Omega = 0``, ``w = 0``), continued up in duty.

    Parameters
    ----------
    vehicle, failed, gyro_sign, damping : see :func:`rate_subsystem`
    step : float
        Arclength step in the scaled variables ``(p, q, r [rad/s], w / 100 [rad/s])``.
    max_points : int
        Per direction from the relaxed hover (four times that for the branch through rest).
    omega_max : float
        Stop the branch through the relaxed hover when ``|Omega|`` exceeds this, rad/s (the branch through
        rest runs to ``duty_max``).

    Returns
    -------
    SpinFamily
        Raises SolverError if the relaxed hover does not exist or the fold does not refine.
    """
    sub = rate_subsystem(vehicle, failed, gyro_sign, damping)
    veh, j = sub.vehicle, sub.working
    eq = solve_equilibrium(veh, failed=sub.failed, gyro_sign=gyro_sign)
    if not eq.exists:
        raise SolverError(f"no relaxed hover to continue from: {eq.reason}")
    scale = np.array([1.0, 1.0, 1.0, 100.0])
    zs = ca.SX.sym("z", 4)
    gj = ca.Function("steady_jac", [zs], [ca.jacobian(sub.residual(zs), zs)])
    z = np.r_[eq.omega_body, eq.rotor_speed[j]]
    for _ in range(20):
        r = np.asarray(sub.residual(z), float).ravel()
        if np.max(np.abs(r)) < FAMILY_TOL * 0.1:
            break
        z[:3] -= np.linalg.solve(np.asarray(gj(z), float)[:, :3], r)
    w_max = sub.speed(veh.motor.duty_max)
    down = _continue(sub, z, -1.0, scale, step, max_points, w_max, omega_max)
    up = _continue(sub, z, +1.0, scale, step, max_points, w_max, omega_max)
    pts = np.array(down[::-1] + up[1:])
    keep = (pts[:, 3] > 0) & (pts[:, 3] <= w_max)
    k_target = len(down) - 1 - int(np.sum(~keep[: len(down) - 1]))
    pts = pts[keep]
    n0 = len(pts)
    rest = np.array(_continue(sub, np.zeros(4), +1.0, scale, step, 4 * max_points, w_max, math.inf))
    rest = rest[(rest[:, 3] >= 0) & (rest[:, 3] <= w_max)]
    pts = np.vstack([pts, rest])
    branch = np.r_[np.zeros(n0, int), np.ones(len(rest), int)]
    xs = ca.SX.sym("x", 4)
    xu = ca.SX.sym("u")
    jac = ca.Function("rates_jac", [xs, xu], [ca.jacobian(sub.f(xs, xu), xs)])
    duty = np.array([sub.duty(p[3]) for p in pts])
    eig = np.array([_sorted_eig(np.asarray(jac(p, d), float)) for p, d in zip(pts, duty, strict=True)])
    res = np.array([np.max(np.abs(np.asarray(sub.residual(p), float))) for p in pts])
    # fold: sign change of dw along the curve, refined on [G, det(dG/dOmega)] = 0
    fold, fold_duty = np.full(4, np.nan), math.nan
    dw = np.diff(pts[:n0, 3])
    idx = np.where(np.sign(dw[1:]) != np.sign(dw[:-1]))[0]
    if idx.size:
        gz = sub.residual(zs)
        h = ca.vertcat(gz, ca.det(ca.jacobian(gz, zs[:3])))
        hf = ca.Function("fold_eq", [zs], [h])
        hj = ca.Function("fold_jac", [zs], [ca.jacobian(h, zs)])
        k = int(idx[np.argmin(pts[idx + 1, 3])])
        zf, ok = _newton(hf, hj, pts[k + 1].copy(), 1e-9, 50)
        if not ok:
            raise SolverError("the fold of the steady-spin family did not refine (Newton on G = det = 0)")
        fold, fold_duty = zf, sub.duty(zf[3])
    meta = {
        "vehicle": veh.name,
        "failed": list(sub.failed),
        "gyro_sign": gyro_sign,
        "damping": list(np.asarray(veh.rotational_damping, float)),
        "working_rotor": j + 1,
        "step": step,
        "target_duty": float(eq.duty[j]),
        "target_omega": list(eq.omega_body),
    }
    return SpinFamily(pts, duty, eig, res, branch, fold, fold_duty, k_target, meta, veh)


def _compiled(fn: ca.Function, jit: bool) -> ca.Function:
    if not jit:
        return fn
    from relaxhover.jit import compile_function

    return compile_function(fn)[0]


def _hold_step(sub: RateSubsystem, hold: float, dt: float) -> ca.Function:
    """RK4 map over ``hold`` seconds (steps of at most ``dt``), duty held: ``F(x[4], u) -> x``."""
    n = max(1, int(math.ceil(hold / dt - 1e-9)))
    return sub.step(hold, n)


# --------------------------------------------------------------------------------------------------------
# basins


@dataclasses.dataclass
class SpinBasins:
    """Result of :func:`spin_basins`: ``converged[d, i, j, k]`` for ``duty[d]``, ``r0[i]``, ``p0[j]``, ``q0[k]``.

    Attributes
    ----------
    duty : (D,) ndarray
    target : (D, 4) ndarray
        The stable family member ``(p, q, r, w)`` of each duty (rad/s).
    r0, p0, q0 : ndarray
        Initial body rates of the grid, rad/s (FRD); the rotor starts at the member's speed.
    converged : (D, R, P, Q) bool ndarray
        ``|Omega(T) - Omega*| < tol``.
    distance : (D, R, P, Q) ndarray
        ``|Omega(T) - Omega*|``, rad/s.
    meta : dict
    """

    duty: np.ndarray
    target: np.ndarray
    r0: np.ndarray
    p0: np.ndarray
    q0: np.ndarray
    converged: np.ndarray
    distance: np.ndarray
    meta: dict

    def threshold(self, d: int, p0: float = 0.0, q0: float = 0.0) -> float:
        """Largest ``r0`` of the grid from which every ``r0' <= r0`` converges at ``(p0, q0)`` (NaN if none)."""
        j = int(np.argmin(np.abs(self.p0 - p0)))
        k = int(np.argmin(np.abs(self.q0 - q0)))
        ok = self.converged[d, :, j, k]
        order = np.argsort(self.r0)
        best = math.nan
        for i in order:
            if not ok[i]:
                break
            best = float(self.r0[i])
        return best

    def samples(self, d: int) -> np.ndarray:
        """Converged grid points of duty index ``d`` as ``(p0, q0, r0, w0)`` rows."""
        rr, pp, qq = np.meshgrid(self.r0, self.p0, self.q0, indexing="ij")
        m = self.converged[d]
        return np.column_stack([pp[m], qq[m], rr[m], np.full(int(m.sum()), self.target[d, 3])])

    def to_npz(self, path):
        """Write ``path`` (.npz) and its ``.meta.json`` atomically."""
        return save_npz(
            path,
            {
                "duty": self.duty,
                "target": self.target,
                "r0": self.r0,
                "p0": self.p0,
                "q0": self.q0,
                "converged": self.converged,
                "distance": self.distance,
            },
            self.meta,
        )

    @classmethod
    def from_npz(cls, path) -> SpinBasins:
        """Read a file written by :meth:`to_npz`."""
        a, meta = load_npz(path)
        return cls(a["duty"], a["target"], a["r0"], a["p0"], a["q0"], a["converged"].astype(bool), a["distance"], meta)


def spin_basins(
    family: SpinFamily,
    duties=(0.14, 0.2, 0.3, 0.45),
    r0=None,
    p0=None,
    q0=None,
    duration: float = 15.0,
    dt: float = 2e-3,
    tol: float = 1.0,
    jit: bool = True,
) -> SpinBasins:
    """Basins of stable family members under their constant duty, on a grid of initial rates.

    Each run starts at ``(p0, q0, r0)`` with the rotor at the member's steady speed and holds the member's
    duty for ``duration`` s (RK4, step ``dt``): one CasADi ``fold`` over time, ``map`` over the grid (two
    threads). A run converged when its final body rates are within ``tol`` (rad/s) of the member's. This
    is conservative: a run still approaching slowly counts as not converged.

    Parameters
    ----------
    family : SpinFamily
    duties : sequence of float
        Steady duties of the members (on the stable branch); the relaxed hover's duty is added.
    r0, p0, q0 : sequences of float, optional
        Grid of initial rates, rad/s. Defaults: r0 in [-30, 0] step 1, p0 = q0 in {-20, -10, 0, 10, 20}.
    duration, dt, tol : float
    jit : bool
        Compile the time step with gcc (VM fallback).
    """
    if duration <= 0 or dt <= 0 or tol <= 0:
        raise InputError("duration, dt and tol must be positive")
    sub = family.subsystem()
    duties = sorted(set(float(d) for d in duties) | {float(family.meta["target_duty"])})
    targets = np.array([family.at_duty(d) for d in duties])
    r0 = np.linspace(-30.0, 0.0, 31) if r0 is None else np.asarray(r0, float)
    p0 = np.linspace(-20.0, 20.0, 5) if p0 is None else np.asarray(p0, float)
    q0 = np.linspace(-20.0, 20.0, 5) if q0 is None else np.asarray(q0, float)
    hold = 0.1
    step = _compiled(_hold_step(sub, hold, dt), jit)
    n_hold = int(round(duration / hold))
    xs, us = ca.MX.sym("x", 4), ca.MX.sym("u")
    fin = ca.Function("basin_run", [xs, us], [step.fold(n_hold)(xs, ca.repmat(us, 1, n_hold))])
    rr, pp, qq = np.meshgrid(r0, p0, q0, indexing="ij")
    x0, u0 = [], []
    for d, tgt in zip(duties, targets, strict=True):
        x0.append(np.vstack([pp.ravel(), qq.ravel(), rr.ravel(), np.full(rr.size, tgt[3])]))
        u0.append(np.full(rr.size, d))
    x0, u0 = np.hstack(x0), np.concatenate(u0)
    xf = np.array(fin.map(x0.shape[1], "thread", 2)(x0, u0[None, :]))
    shape = (len(duties), *rr.shape)
    dist = np.linalg.norm(xf[:3].T.reshape(shape + (3,)) - targets[:, None, None, None, :3], axis=-1)
    dist = np.where(np.isfinite(dist), dist, np.inf)
    meta = dict(family.meta, duration=duration, dt=dt, tol=tol)
    return SpinBasins(np.array(duties), targets, r0, p0, q0, dist < tol, dist, meta)


# --------------------------------------------------------------------------------------------------------
# reachable yaw rate


@dataclasses.dataclass
class ReachableYaw:
    """Result of :func:`reachable_yaw`: the most negative yaw rate found from rest against time.

    Attributes
    ----------
    t : (K,) ndarray
        Times, s.
    r_min : (K,) ndarray
        Most negative yaw rate of the beam at each time, no bound on p, q (rad/s).
    r_min_bounded : (K,) ndarray
        The same with ``|p|, |q| <= pq_bound`` along the whole path (rad/s).
    best_state, best_state_bounded : (K, 4) ndarray
        ``(p, q, r, w)`` of those states.
    meta : dict
    """

    t: np.ndarray
    r_min: np.ndarray
    r_min_bounded: np.ndarray
    best_state: np.ndarray
    best_state_bounded: np.ndarray
    meta: dict

    def at(self, t: float) -> tuple[float, float]:
        """``(r_min, r_min_bounded)`` at the grid time closest to ``t`` (s)."""
        k = int(np.argmin(np.abs(self.t - t)))
        return float(self.r_min[k]), float(self.r_min_bounded[k])

    def to_npz(self, path):
        """Write ``path`` (.npz) and its ``.meta.json`` atomically."""
        return save_npz(
            path,
            {
                "t": self.t,
                "r_min": self.r_min,
                "r_min_bounded": self.r_min_bounded,
                "best_state": self.best_state,
                "best_state_bounded": self.best_state_bounded,
            },
            self.meta,
        )

    @classmethod
    def from_npz(cls, path) -> ReachableYaw:
        """Read a file written by :meth:`to_npz`."""
        a, meta = load_npz(path)
        return cls(a["t"], a["r_min"], a["r_min_bounded"], a["best_state"], a["best_state_bounded"], meta)


def _beam(step, x0, levels, n_steps, width, cells, r_sign, pq_bound, seed):
    """Beam search: per step every kept state x every duty level; one state per cell, best ``r_sign r``."""
    rng = np.random.default_rng(seed)
    xs = x0[:, None]
    r_best, x_best = [], []
    lv = np.asarray(levels, float)
    mapped = {}
    for _ in range(n_steps):
        m = xs.shape[1] * lv.size
        if m not in mapped:
            mapped[m] = step.map(m, "thread", 2)
        xn = np.array(mapped[m](np.repeat(xs, lv.size, axis=1), np.tile(lv, xs.shape[1])[None, :]))
        ok = np.all(np.isfinite(xn), axis=0)
        if pq_bound is not None:
            ok &= (np.abs(xn[0]) <= pq_bound) & (np.abs(xn[1]) <= pq_bound)
        xn = xn[:, ok]
        if xn.shape[1] == 0:
            r_best.append(math.nan)
            x_best.append(np.full(4, np.nan))
            break
        key = np.floor(xn / cells[:, None]).astype(np.int64)
        score = -r_sign * xn[2]
        order = np.lexsort((score, *key[::-1]))
        kk = key[:, order]
        first = np.r_[True, np.any(kk[:, 1:] != kk[:, :-1], axis=0)]
        xn = xn[:, order[first]]
        xn = xn[:, np.argsort(-r_sign * xn[2], kind="stable")]
        r_best.append(float(xn[2, 0]))
        x_best.append(xn[:, 0].copy())
        if xn.shape[1] > width:  # half the most negative r, half a seeded random draw of the other cells
            k = width // 2
            rest = k + rng.choice(xn.shape[1] - k, width - k, replace=False)
            xn = xn[:, np.r_[np.arange(k), np.sort(rest)]]
        xs = xn
    return np.array(r_best), np.array(x_best)


def reachable_yaw(
    vehicle="minnie",
    failed=(2, 3, 4),
    gyro_sign="physical",
    damping=None,
    horizon=10.0,
    hold=0.04,
    levels=8,
    width=1000,
    pq_bound=30.0,
    dt=2e-3,
    w0=None,
    seed=0,
    jit=True,
) -> ReachableYaw:
    """Most negative yaw rate reachable from rest found by a bounded beam search (module docstring).

    From ``p = q = r = 0`` and the working rotor at ``w0`` (default: the hover speed of the intact
    vehicle, every rotor carrying ``m g / n``), each step holds one of ``levels`` evenly spaced duties in
    ``[duty_min, duty_max]`` for ``hold`` s. Of all children, one per cell of size
    ``(10, 10, 1, 100)`` in ``(p, q, r, w)`` is kept (the most negative r); of those the ``width / 2``
    most negative and a random draw (seeded: deterministic) of ``width / 2`` others go on. The search runs
    twice: without a bound on ``p, q`` and with ``|p|, |q| <= pq_bound``.
    "Most negative" is along the sign of the relaxed hover's yaw rate. The result bounds the reachable set
    from inside only.

    Parameters
    ----------
    vehicle, failed, gyro_sign, damping : see :func:`rate_subsystem`
    horizon, hold, dt : float
        Search length, duty hold and RK4 step, s.
    levels, width : int
    pq_bound : float
        rad/s.
    w0 : float, optional
        Initial rotor speed, rad/s.
    seed : int
        Seed of the random half of the beam.
    jit : bool
    """
    if horizon <= 0 or hold <= 0 or dt <= 0 or levels < 2 or width < 1 or not pq_bound > 0:
        raise InputError("horizon, hold, dt, pq_bound must be positive, levels >= 2 and width >= 1")
    sub = rate_subsystem(vehicle, failed, gyro_sign, damping)
    veh = sub.vehicle
    eq = solve_equilibrium(veh, failed=sub.failed, gyro_sign=gyro_sign)
    r_sign = float(np.sign(eq.omega_body[2])) if eq.exists and eq.omega_body[2] != 0 else -1.0
    if w0 is None:
        w0 = math.sqrt(veh.mass * veh.gravity / veh.n_rotors / float(veh.rotors.thrust_coefficient[sub.working]))
    step = _compiled(_hold_step(sub, hold, dt), jit)
    lv = np.linspace(veh.motor.duty_min, veh.motor.duty_max, int(levels))
    n_steps = int(round(horizon / hold))
    cells = np.array([10.0, 10.0, 1.0, 100.0])
    x0 = np.array([0.0, 0.0, 0.0, float(w0)])
    r1, x1 = _beam(step, x0, lv, n_steps, int(width), cells, r_sign, None, seed)
    r2, x2 = _beam(step, x0, lv, n_steps, int(width), cells, r_sign, float(pq_bound), seed)
    t = hold * np.arange(1, n_steps + 1)
    pad = lambda a, shape: np.concatenate([a, np.full((n_steps - len(a),) + shape, np.nan)])  # noqa: E731
    meta = {
        "vehicle": veh.name,
        "failed": list(sub.failed),
        "gyro_sign": gyro_sign,
        "damping": list(np.asarray(veh.rotational_damping, float)),
        "horizon": horizon,
        "hold": hold,
        "levels": int(levels),
        "width": int(width),
        "pq_bound": pq_bound,
        "dt": dt,
        "w0": float(w0),
        "r_sign": r_sign,
        "seed": int(seed),
    }
    return ReachableYaw(t, pad(r1, ()), pad(r2, ()), pad(x1, (4,)), pad(x2, (4,)), meta)


# --------------------------------------------------------------------------------------------------------
# the evidence


def evidence_section(
    out_dir, vehicle="minnie", gyro_sign="physical", damping=None, quick=False, *, failed=(2, 3, 4), jit=True
):
    """Compute the family, basins and reachable yaw rate; write npz + PNG files; return markdown.

    Parameters
    ----------
    out_dir : path
        Folder for ``spin_family.npz``, ``spin_basins.npz``, ``reachable_yaw.npz`` and the PNGs (created).
    vehicle, gyro_sign, damping : see :func:`rate_subsystem`
    quick : bool
        Coarser basin grid and a narrower beam.
    failed : tuple of int
        1-based failed motors (all but one).
    jit : bool

    Returns
    -------
    markdown : str
        A findings section (tables refer to the figures by file name).
    figures : list of pathlib.Path
    summary : dict
        Fold, stability limit, basin thresholds, reachable yaw rates (JSON-ready).
    """
    from matplotlib.figure import Figure

    from relaxhover.plotting import save_png

    from .plots import plot_basins, plot_family, plot_reachable

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fam = steady_spin_family(vehicle, failed, gyro_sign, damping)
    lo, hi = fam.stable_branch()
    d_lo = float(fam.duty[lo])
    duties = [d for d in (0.14, 0.2, 0.3, 0.45) if fam.duty[lo : hi + 1].min() <= d <= fam.duty[lo : hi + 1].max()]
    if quick:
        bas = spin_basins(
            fam,
            duties,
            r0=np.linspace(-30, 0, 16),
            p0=np.linspace(-30, 30, 7),
            q0=np.linspace(-30, 30, 7),
            duration=12.0,
            jit=jit,
        )
        reach = reachable_yaw(vehicle, failed, gyro_sign, fam.meta["damping"], horizon=10.0, width=300, jit=jit)
    else:
        bas = spin_basins(
            fam, duties, r0=np.linspace(-30, 0, 31), p0=np.linspace(-30, 30, 13), q0=np.linspace(-30, 30, 13), jit=jit
        )
        reach = reachable_yaw(vehicle, failed, gyro_sign, fam.meta["damping"], horizon=10.0, width=1000, jit=jit)
    fam.to_npz(out / "spin_family.npz")
    bas.to_npz(out / "spin_basins.npz")
    reach.to_npz(out / "reachable_yaw.npz")
    figs = []
    fig = Figure(figsize=(20, 4.5))
    axs = fig.subplots(1, 4)
    plot_family(fam, "r", axs[0])
    plot_family(fam, "p", axs[1])
    plot_family(fam, "q", axs[2])
    plot_family(fam, "max_real", axs[3])
    axs[3].set_ylim(-3, 3)
    fig.suptitle(f"steady-spin family, {fam.meta['vehicle']}, {gyro_sign} sign")
    fig.tight_layout()
    figs.append(save_png(fig, out / "spin_family.png", dpi=110))
    r_show = [0.0, -4.0, -8.0, -12.0]
    fig = Figure(figsize=(4 * len(r_show), 4))
    axs = fig.subplots(1, len(r_show))
    d0 = 0
    for ax, rv in zip(axs, r_show, strict=True):
        plot_basins(bas, d0, rv, ax)
    fig.suptitle("initial rates that converge under the constant duty (green), rotor at the steady speed")
    fig.tight_layout()
    figs.append(save_png(fig, out / "spin_basins.png", dpi=110))
    fig = Figure(figsize=(7, 4))
    plot_reachable(reach, bas, fam, fig.subplots())
    fig.tight_layout()
    figs.append(save_png(fig, out / "reachable_yaw.png", dpi=110))
    lim = fam.stability_limit()
    thr = [
        {
            "duty": float(bas.duty[d]),
            "r": float(bas.target[d, 2]),
            "w": float(bas.target[d, 3]),
            "r0_pq0": bas.threshold(d),
            "r0_pq_steady": bas.threshold(d, bas.target[d, 0], bas.target[d, 1]),
            "fraction": float(bas.converged[d].mean()),
        }
        for d in range(len(bas.duty))
    ]
    times = [t for t in (1.0, 2.0, 5.0, 10.0) if t <= reach.t[-1] + 1e-9]
    summary = {
        "vehicle": fam.meta["vehicle"],
        "gyro_sign": gyro_sign,
        "damping": fam.meta["damping"],
        "target": {"omega": fam.meta["target_omega"], "duty": fam.meta["target_duty"]},
        "fold": None
        if not np.isfinite(fam.fold_duty)
        else {
            "p": float(fam.fold[0]),
            "q": float(fam.fold[1]),
            "r": float(fam.fold[2]),
            "w": float(fam.fold[3]),
            "duty": fam.fold_duty,
        },
        "stability_limit": None if lim is None else {"r": float(lim[0][2]), "w": float(lim[0][3]), "duty": lim[1]},
        "stable_duty_range": [d_lo, float(fam.duty[hi])],
        "rest_branch": _rest_summary(fam),
        "basins": thr,
        "reachable": [{"t": t, "r_any": reach.at(t)[0], "r_bounded": reach.at(t)[1]} for t in times],
        "pq_bound": reach.meta["pq_bound"],
        "quick": bool(quick),
    }
    md = _markdown(summary, [f.name for f in figs])
    return md, figs, summary


def _rest_summary(fam: SpinFamily):
    m = fam.branch == 1
    if not m.any():
        return None
    st = fam.stable[m]
    return {"duty_max": float(fam.duty[m].max()), "all_stable": bool(st.all()),
            "r_range": [float(fam.x[m, 2].min()), float(fam.x[m, 2].max())],
            "omega_max": float(np.linalg.norm(fam.x[m, :3], axis=1).max())}  # fmt: skip


def _markdown(s: dict, figs) -> str:
    lines = [
        f"### One-rotor steady spins ({s['vehicle']}, {s['gyro_sign']} gyro sign, "
        f"Gamma = {s['damping'][2]:g} N m s/rad)",
        "",
    ]
    f = s["fold"]
    if f is None:
        lines.append("The steady-spin family has no fold in duty between the relaxed hover and rest.")
    else:
        lines.append(
            f"The steady-spin family folds at duty {f['duty']:.4f} (r = {f['r']:.2f} rad/s, "
            f"w = {f['w']:.1f} rad/s, p = {f['p']:.2f} rad/s)."
        )
    if s["stability_limit"] is not None:
        lm = s["stability_limit"]
        lines.append(
            f"It is stable from the relaxed hover (duty {s['target']['duty']:.3f}) down to duty "
            f"{lm['duty']:.4f} (r = {lm['r']:.2f} rad/s, w = {lm['w']:.0f} rad/s), where it loses "
            "stability; no quasi-static duty ramp connects rest to the relaxed hover."
        )
    rb = s.get("rest_branch")
    if rb is not None:
        r_lo, r_hi = (round(v, 1) + 0.0 for v in rb["r_range"])
        lines.append(
            f"The branch of steady spins through rest reaches duty {rb['duty_max']:.2f}"
            f"{' and is stable all the way' if rb['all_stable'] else ''}: a flat spin, |Omega| up to "
            f"{rb['omega_max']:.0f} rad/s, with r only between {r_lo:.1f} and {r_hi:.1f} rad/s. Slow duty "
            "changes from rest follow it, not the relaxed-hover branch."
        )
    lines += [
        "",
        "| duty | steady r [rad/s] | converges from r0 <= (p0 = q0 = 0) | (p0, q0 at the steady values) "
        "| share of the grid |",
        "|---|---|---|---|---|",
    ]
    for b in s["basins"]:
        lines.append(
            f"| {b['duty']:.3f} | {b['r']:.1f} | {b['r0_pq0']:.0f} | {b['r0_pq_steady']:.0f} | "
            f"{100 * b['fraction']:.0f} % |"
        )
    lines += [
        "",
        f"| horizon from rest | most negative r found, any p, q | with abs(p), abs(q) <= {s['pq_bound']:g} |",
        "|---|---|---|",
    ]
    for r in s["reachable"]:
        lines.append(f"| {r['t']:g} s | {r['r_any']:.1f} | {r['r_bounded']:.1f} |")
    lines += [
        "",
        "Reachable yaw rates come from a bounded beam search: they bound the reachable set from inside only.",
        "",
    ]
    lines += [f"![{n}]({n})" for n in figs]
    return "\n".join(lines) + "\n"
