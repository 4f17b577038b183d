"""The rates subsystem of one working rotor and its steady-spin family: continuation, fold and stability.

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

* :class:`RateSubsystem` / :func:`rate_subsystem`: the subsystem as CasADi Functions, its steady duty and
  speed, and its RK4 hold step (:meth:`RateSubsystem.hold_step`, shared by the basins and the beam search).
* :func:`steady_spin_family`: pseudo-arclength continuation of the curve from the relaxed hover, down in
  duty through the fold and along the branch beyond it, and up to ``duty_max``; the eigenvalues at every
  point; the fold refined by Newton's method on ``[G = 0, det(dG/dOmega) = 0]``.

Built on it: the basins of the family's stable members (:mod:`analysis.spinup.basins`), the yaw rate
reachable from rest (:mod:`analysis.spinup.reach`) and the evidence section of reports and
``relaxhover spinup-evidence`` (:mod:`analysis.spinup.evidence`). The physics is described in
``docs/ocp-from-hover.md``.
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np

from relaxhover.equilibrium import solve_equilibrium
from relaxhover.errors import InputError, SolverError
from relaxhover.io import load_npz, save_npz
from relaxhover.jit import rk4_interval
from relaxhover.plant import gyro_factor, rotational_dynamics, steady_duty
from relaxhover.vehicle import Vehicle, load_vehicle

__all__ = [
    "FAMILY_TOL",
    "RateSubsystem",
    "SpinFamily",
    "rate_subsystem",
    "steady_spin_family",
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
        """``F(x[4], u) -> x`` after ``dt`` s of RK4 (``substeps`` steps, duty held).

        Parameters
        ----------
        dt : float
            Duration of the step, s.
        substeps : int
            Number of RK4 steps of ``dt / substeps`` each.

        Returns
        -------
        casadi.Function
            ``rate_step(x[4], u) -> x``: rates (FRD, rad/s) and rotor speed (rad/s) after ``dt`` s at the
            dimensionless duty ``u``.
        """
        x, u = ca.SX.sym("x", 4), ca.SX.sym("u")
        return ca.Function("rate_step", [x, u], [rk4_interval(lambda a, b: self.f(a, b), x, u, dt, substeps)])

    def hold_step(self, hold: float, dt: float, jit: bool = False) -> ca.Function:
        """RK4 map over ``hold`` seconds (steps of at most ``dt``), duty held: ``F(x[4], u) -> x``.

        Parameters
        ----------
        hold : float
            Duration of the held duty, s.
        dt : float
            Largest RK4 step, s (``ceil(hold / dt)`` steps of ``hold / n``).
        jit : bool
            Compile with gcc (:func:`relaxhover.jit.compile_function`, CasADi VM fallback).

        Returns
        -------
        casadi.Function
            ``F(x[4], u) -> x``: rates (FRD, rad/s) and rotor speed (rad/s) after ``hold`` s at duty ``u``.
        """
        n = max(1, int(math.ceil(hold / dt - 1e-9)))
        fn = self.step(hold, n)
        if not jit:
            return fn
        from relaxhover.jit import compile_function

        return compile_function(fn)[0]


def rate_subsystem(vehicle="minnie", failed=(2, 3, 4), gyro_sign="physical", damping=None) -> RateSubsystem:
    """Build :class:`RateSubsystem` for a vehicle with exactly one working rotor.

    Parameters
    ----------
    vehicle : Vehicle or str
        Vehicle (bundled name, file or object).
    failed : tuple of int
        1-based failed motors; all but one rotor.
    gyro_sign : {"physical", "paper"}
        Gyroscopic sign (docs/model.md §M4).
    damping : float or 3 floats, optional
        Gamma override, N m s/rad (body FRD axes).

    Returns
    -------
    RateSubsystem
        The subsystem of the working rotor.

    Raises
    ------
    InputError
        Invalid motor numbers or not exactly one working rotor.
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
        return rate_subsystem(
            self.vehicle if self.vehicle is not None else m["vehicle"], m["failed"], m["gyro_sign"], m["damping"]
        )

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
    vehicle : Vehicle or str
        Vehicle (bundled name, file or object).
    failed : tuple of int
        1-based failed motors; all but one rotor.
    gyro_sign : {"physical", "paper"}
        Gyroscopic sign (docs/model.md §M4).
    damping : float or 3 floats, optional
        Gamma override, N m s/rad (body FRD axes).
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
        Both branches, with eigenvalues, residuals and the refined fold.

    Raises
    ------
    SolverError
        The relaxed hover does not exist or the fold does not refine.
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
