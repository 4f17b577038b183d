"""Linearisation of the plant about a relaxed hover (or the static hover) in body-frame coordinates.

A relaxed hover (:mod:`relaxhover.equilibrium`) is periodic in NED but an *equilibrium* of the
body-frame dynamics of the reduced state (all FRD body axes, SI units)::

    x = [p, q, r,  xi_1, xi_2,  w_1 .. w_n,  v_down]        u = duty cycles of the working rotors

* ``Omega_b = [p, q, r]`` (rad/s) obeys Euler's equation with the rotor wrench (paper Eqs. 1, 8, 9); it
  does not depend on attitude or velocity (no body aerodynamics, docs/model.md §M10).
* ``n_b = M_bg [0, 0, -1]`` is the inertial up-vector in body axes (unit norm), ``n_b_dot = -Omega x n_b``.
  It is parametrised by two coordinates ``xi`` of a chart, so the constraint ``|n_b| = 1`` adds no
  spurious zero eigenvalue (the 3-vector linearisation has one, see :func:`naive_up_vector_jacobian`):

  - ``chart="tangent"`` (default): gnomonic chart on the tangent plane at the equilibrium axis ``n0``,
    ``n = (n0 + T xi)/|n0 + T xi|``, ``xi = T^T n / (n0^T n)``, ``T = [t1, t2]`` orthonormal,
    ``t1 x t2 = n0``, ``t1`` = body x-axis projected onto the plane (body y if nearly parallel);
  - ``chart="xy"``: ``xi = (n_x, n_y)``, ``n_z = -sqrt(1 - n_x^2 - n_y^2)`` (needs ``n_z < 0``), the
    coordinates of the classic reduced-attitude model (Mueller & D'Andrea 2014).
* ``w_i`` rotor speeds (rad/s) follow the DC-motor law (paper Eq. 7); failed rotors have duty 0
  (the failure block multiplies their duty by zero, docs/model.md §M11) and no input column.
* ``v_down`` (m/s) is the NED vertical velocity, ``v_down_dot = g - n_b . F_b / m``.

Eigenvalue structure: the (Omega, w) block does not depend on ``xi`` or ``v_down``, so the spectrum is
that block's eigenvalues plus the tilt pair ``+-j |Omega_0|`` (the inertial direction of the spin
axis is neutral without control: the body sees the fixed vertical rotate at the spin rate; a double
zero at the static hover) plus one physical zero of ``v_down`` (no aerodynamic drag).

All derivatives are exact (CasADi automatic differentiation of the plant's own expressions,
:meth:`relaxhover.plant.Plant.xdot`). The gyroscopic sign follows the ``gyro_sign`` argument
(docs/model.md §M4).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from .errors import InputError, SolverError
from .io import load_npz, save_npz
from .plant import Plant, gyro_factor
from .vehicle import Vehicle

if TYPE_CHECKING:  # python-control is imported where it is used: it takes seconds to import
    import control

__all__ = [
    "CHARTS",
    "Linearization",
    "linearize",
    "linearize_relaxed_hover",
    "tangent_basis",
    "reduced_attitude_model",
    "naive_up_vector_jacobian",
    "pbh_uncontrollable",
]

CHARTS = ("tangent", "xy")
_EQ_TOL = 1e-6  # max |x_dot| accepted at the expansion point (rad/s^2, rad/s, m/s^2; SI)


def tangent_basis(n0) -> np.ndarray:
    """Orthonormal ``T = [t1, t2]`` (3x2) of the plane normal to the unit vector ``n0``, ``t1 x t2 = n0``."""
    n0 = np.asarray(n0, dtype=float)
    n0 = n0 / np.linalg.norm(n0)
    a = np.array([1.0, 0.0, 0.0]) if abs(n0[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = a - (a @ n0) * n0
    t1 /= np.linalg.norm(t1)
    return np.column_stack([t1, np.cross(n0, t1)])


@dataclass(frozen=True, eq=False)
class Linearization:
    """Linear model ``dx_dot = A dx + B du`` about an equilibrium (module docstring).

    Attributes
    ----------
    sys : control.StateSpace
        Continuous-time model, all states as outputs, named states/inputs/outputs.
    attitude : control.StateSpace
        Subsystem of the body rates, tilt coordinates and working rotor speeds.
    state_names, input_names : list of str
    x0 : (nx,) ndarray
        Expansion point in the reduced coordinates (``xi = 0`` for the tangent chart).
    u0 : (m,) ndarray
        Duty cycles of the working rotors.
    eigenvalues : ndarray
        Of A, sorted by real part (1/s).
    tilt_basis : (3, 2) ndarray
        ``T`` of the tangent chart (for ``chart="xy"``: ``dn/dxi`` at the point).
    up_axis : (3,) ndarray
        ``n0``, the body-frame up axis at the equilibrium.
    controllable_attitude : bool
        PBH test of ``attitude`` (all its modes controllable from the working duties).
    attitude_uncontrollable : ndarray
        Eigenvalues of ``attitude`` that fail the PBH test.
    residual : float
        max |x_dot| of the nonlinear reduced model at ``(x0, u0)``.
    failed : tuple of int
        1-based failed motors. ``gyro_sign``, ``chart``: as used.
    """

    sys: control.StateSpace
    attitude: control.StateSpace
    state_names: list
    input_names: list
    x0: np.ndarray
    u0: np.ndarray
    eigenvalues: np.ndarray
    tilt_basis: np.ndarray
    up_axis: np.ndarray
    controllable_attitude: bool
    attitude_uncontrollable: np.ndarray
    residual: float
    failed: tuple
    gyro_sign: str
    chart: str
    vehicle: str = ""

    @property
    def A(self) -> np.ndarray:  # noqa: N802 - control-theory name
        """State matrix of :attr:`sys`."""
        return np.asarray(self.sys.A)

    @property
    def B(self) -> np.ndarray:  # noqa: N802
        """Input matrix of :attr:`sys`."""
        return np.asarray(self.sys.B)

    def index(self, *names) -> list[int]:
        """State indices of the given state names."""
        return [self.state_names.index(n) for n in names]

    def to_npz(self, path) -> None:
        """Write A, B, expansion point and eigenvalues (+ meta.json) atomically."""
        arrays = {
            "A": self.A,
            "B": self.B,
            "x0": self.x0,
            "u0": self.u0,
            "eigenvalues": self.eigenvalues,
            "tilt_basis": self.tilt_basis,
            "up_axis": self.up_axis,
            "attitude_uncontrollable": self.attitude_uncontrollable,
        }
        meta = {
            "state_names": self.state_names,
            "input_names": self.input_names,
            "failed": list(self.failed),
            "gyro_sign": self.gyro_sign,
            "chart": self.chart,
            "vehicle": self.vehicle,
            "controllable_attitude": self.controllable_attitude,
            "residual": self.residual,
            "attitude_states": list(self.attitude.state_labels),
        }
        save_npz(path, arrays, meta)

    @classmethod
    def from_npz(cls, path) -> Linearization:
        """Read a linearization written by :meth:`to_npz`."""
        import control

        arr, meta = load_npz(path)
        names, inputs = meta["state_names"], meta["input_names"]
        sys = control.ss(arr["A"], arr["B"], np.eye(len(names)), 0.0, states=names, inputs=inputs, outputs=names)
        att = _subsystem(sys, names, meta["attitude_states"])
        return cls(
            sys=sys,
            attitude=att,
            state_names=names,
            input_names=inputs,
            x0=arr["x0"],
            u0=arr["u0"],
            eigenvalues=arr["eigenvalues"],
            tilt_basis=arr["tilt_basis"],
            up_axis=arr["up_axis"],
            controllable_attitude=bool(meta["controllable_attitude"]),
            attitude_uncontrollable=arr["attitude_uncontrollable"],
            residual=float(meta["residual"]),
            failed=tuple(meta["failed"]),
            gyro_sign=meta["gyro_sign"],
            chart=meta["chart"],
            vehicle=meta.get("vehicle", ""),
        )


def _subsystem(sys, names, keep):
    import control

    idx = [list(names).index(n) for n in keep]
    a = np.asarray(sys.A)[np.ix_(idx, idx)]
    b = np.asarray(sys.B)[idx]
    return control.ss(
        a,
        b,
        np.eye(len(idx)),
        0.0,
        states=list(keep),
        inputs=list(sys.input_labels),
        outputs=list(keep),
        name="attitude",
    )


def _up_vector(xi, n0, tb, chart):
    """Return the unit up-vector n_b(xi) of the chart (CasADi)."""
    if chart == "tangent":
        v = ca.DM(n0) + ca.mtimes(ca.DM(tb), xi)
        return v / ca.norm_2(v)
    return ca.vertcat(xi[0], xi[1], -ca.sqrt(1 - xi[0] ** 2 - xi[1] ** 2))


def _chart_rate(n, n_dot, n0, tb, chart):
    """xi_dot for n_dot at n (exact derivative of the inverse chart)."""
    if chart == "tangent":
        t, c = ca.DM(tb), ca.DM(n0)
        s = ca.dot(c, n)
        return (ca.mtimes(t.T, n_dot) * s - ca.mtimes(t.T, n) * ca.dot(c, n_dot)) / s**2
    return n_dot[0:2]


def reduced_model_function(plant: Plant, failed, n0, chart: str = "tangent") -> ca.Function:
    """CasADi Function ``f(x, u_work) -> x_dot`` of the reduced state (module docstring).

    Parameters
    ----------
    plant : Plant
        The plant whose expressions are used (gyro sign and damping built in).
    failed : iterable of int
        1-based motor numbers of the failed rotors (duty 0, no input).
    n0 : (3,) array
        Up axis ``n_b`` at the expansion point, unit vector, FRD (the centre of the tangent chart).
    chart : {"tangent", "xy"}, default "tangent"
        Coordinates ``xi`` of the up axis (module docstring).

    Returns
    -------
    casadi.Function
        ``f_reduced(x[6+n], u[m]) -> xdot``: ``x = [p, q, r, xi_1, xi_2, w_1 .. w_n, v_down]`` (rad/s, -, rad/s,
        m/s), ``u`` the duty cycles of the ``m`` working rotors.
    """
    if chart not in CHARTS:
        raise InputError(f"chart must be one of {', '.join(CHARTS)}, got {chart!r}")
    veh = plant.vehicle
    n = veh.n_rotors
    work = [i for i in range(n) if i + 1 not in set(failed)]
    tb = tangent_basis(n0)
    x = ca.SX.sym("x", 6 + n)
    uw = ca.SX.sym("u", len(work))
    om, xi, w, _vd = x[0:3], x[3:5], x[5 : 5 + n], x[5 + n]
    u_all = [0] * n
    for a, i in enumerate(work):
        u_all[i] = uw[a]
    u = ca.vertcat(*u_all)
    # Omega_dot, w_dot and the specific rotor force from the plant's own expressions: the full state has
    # V = 0 and q = identity, which Omega_dot and w_dot do not depend on (no body aerodynamics), and
    # V_dot(V = 0, q = 1) = F_b/m + g e_z.
    x_full = ca.vertcat(ca.DM.zeros(3), om, ca.DM([1.0, 0.0, 0.0, 0.0]), ca.DM.zeros(3), w)
    xd = plant.xdot(x_full, u)
    f_m = xd[0:3] - ca.DM([0.0, 0.0, veh.gravity])
    nb = _up_vector(xi, n0, tb, chart)
    n_dot = -ca.cross(om, nb)
    xdot = ca.vertcat(xd[3:6], _chart_rate(nb, n_dot, n0, tb, chart), xd[13 : 13 + n], veh.gravity - ca.dot(nb, f_m))
    return ca.Function("f_reduced", [x, uw], [xdot], ["x", "u"], ["xdot"])


def _scaled_pbh(a, b, scale, rtol=1e-9):
    """Eigenvalues failing the PBH rank test of (A, B) after the diagonal similarity ``scale``."""
    s = np.asarray(scale, dtype=float)
    an = (a / s[None, :]) * s[:, None]  # D^-1 A D with D = diag(1/s)  (x_scaled = s * x)
    bn = b * s[:, None]
    bad = []
    for lam in np.linalg.eigvals(an):
        m = np.hstack([an - lam * np.eye(a.shape[0]), bn])
        sv = np.linalg.svd(m, compute_uv=False)
        if sv[-1] <= rtol * sv[0]:
            bad.append(lam)
    return np.array(bad, dtype=complex)


def pbh_uncontrollable(sys: control.StateSpace, scale=None, rtol: float = 1e-9) -> np.ndarray:
    """Eigenvalues of ``sys`` that are not controllable (PBH test, smallest singular value relative).

    Parameters
    ----------
    sys : control.StateSpace
        The model (its A and B are used).
    scale : sequence of float, optional
        Per-state factors of the similarity ``x_scaled = scale * x`` applied before the test (default 1).
    rtol : float, default 1e-9
        An eigenvalue ``lam`` fails when the smallest singular value of ``[A - lam I, B]`` is at most
        ``rtol`` times the largest.

    Returns
    -------
    ndarray of complex
        The eigenvalues (1/s) of the scaled A that fail the test (empty: controllable).
    """
    a, b = np.asarray(sys.A), np.asarray(sys.B)
    return _scaled_pbh(a, b, np.ones(a.shape[0]) if scale is None else scale, rtol)


def linearize(
    vehicle: Vehicle, equilibrium, gyro_sign: str | None = None, damping=None, chart: str = "tangent"
) -> Linearization:
    """Linearise the reduced body-frame dynamics about an equilibrium.

    Parameters
    ----------
    vehicle : Vehicle
        Vehicle parameters.
    equilibrium : Equilibrium or object
        Needs ``omega_body`` (rad/s), ``thrust_axis_body`` (unit up-axis, FRD), ``rotor_speed`` (rad/s),
        ``duty``, ``failed`` (1-based); ``gyro_sign`` and ``damping`` are taken from it when present.
    gyro_sign : {"physical", "paper"}, optional
        Defaults to ``equilibrium.gyro_sign`` (else ``"physical"``).
    damping : float or 3 floats, optional
        Gamma (N m s/rad); defaults to ``equilibrium.damping`` if finite, else the vehicle's.
    chart : {"tangent", "xy"}
        Coordinates of the up axis (module docstring).

    Returns
    -------
    Linearization
        The linear model, its eigenvalues and the PBH test of the attitude subsystem.

    Raises
    ------
    InputError
        No equilibrium, wrong sizes, or the point is not an equilibrium of the model (max |x_dot| > 1e-6).
    """
    import control

    if not getattr(equilibrium, "exists", True):
        raise InputError("no equilibrium to linearise about: " + getattr(equilibrium, "reason", ""))
    gyro_sign = gyro_sign or getattr(equilibrium, "gyro_sign", "physical")
    gyro_factor(gyro_sign)
    if damping is None:
        dmp = np.asarray(getattr(equilibrium, "damping", np.full(3, np.nan)), dtype=float)
        damping = dmp if np.all(np.isfinite(dmp)) else None
    plant = Plant(vehicle, gyro_sign=gyro_sign, damping=damping)
    n = vehicle.n_rotors
    failed = tuple(int(f) for f in getattr(equilibrium, "failed", ()))
    if any(not 1 <= f <= n for f in failed):
        raise InputError(f"failed motors {failed} outside 1..{n}")
    work = [i for i in range(n) if i + 1 not in set(failed)]
    om0 = np.asarray(equilibrium.omega_body, dtype=float)
    n0 = np.asarray(equilibrium.thrust_axis_body, dtype=float)
    w0 = np.asarray(equilibrium.rotor_speed, dtype=float)
    duty = np.asarray(equilibrium.duty, dtype=float)
    if om0.shape != (3,) or n0.shape != (3,) or w0.shape != (n,) or duty.shape != (n,):
        raise InputError("equilibrium arrays have the wrong size for this vehicle")
    if abs(np.linalg.norm(n0) - 1) > 1e-9:
        raise InputError(f"thrust_axis_body must be a unit vector, |n| = {np.linalg.norm(n0):.3g}")
    if chart == "xy" and not n0[2] < 0:
        raise InputError("chart 'xy' needs an up-axis with n_z < 0")
    f = reduced_model_function(plant, failed, n0, chart)
    xi0 = np.zeros(2) if chart == "tangent" else n0[:2]
    x0 = np.concatenate([om0, xi0, w0, [0.0]])
    u0 = duty[work]
    xs, us = ca.SX.sym("x", x0.size), ca.SX.sym("u", u0.size)
    jac = ca.Function("reduced_jacobian", [xs, us], [ca.jacobian(f(xs, us), xs), ca.jacobian(f(xs, us), us), f(xs, us)])
    a, b, xd = (np.array(v, dtype=float) for v in jac(x0, u0))
    residual = float(np.max(np.abs(xd)))
    if not residual <= _EQ_TOL:
        raise InputError(f"not an equilibrium of the model: max |x_dot| = {residual:.3g} (> {_EQ_TOL:g})")
    tilt = ["xi1", "xi2"] if chart == "tangent" else ["n_x", "n_y"]
    names = ["p", "q", "r", *tilt, *[f"w_rotor{i + 1}" for i in range(n)], "v_down"]
    inputs = [f"u{i + 1}" for i in work]
    b = b.reshape(x0.size, len(work))
    sys = control.ss(
        a,
        b,
        np.eye(x0.size),
        0.0,
        states=names,
        inputs=inputs,
        outputs=names,
        name=f"relaxed_hover_{''.join(map(str, failed)) or 'none'}",
    )
    att_names = ["p", "q", "r", *tilt, *[f"w_rotor{i + 1}" for i in work]]
    att = _subsystem(sys, names, att_names)
    # similarity scaling for the PBH test: rates by max(1, |Omega|), rotor speeds by max(w0)
    wscale = max(1.0, float(np.max(w0)))
    oscale = max(1.0, float(np.linalg.norm(om0)))
    scale = [1 / oscale] * 3 + [1.0, 1.0] + [1 / wscale] * len(work)
    unc = pbh_uncontrollable(att, scale)
    ev = np.linalg.eigvals(a)
    tb = tangent_basis(n0)
    if chart == "xy":
        tb = np.array([[1.0, 0.0], [0.0, 1.0], [-n0[0] / n0[2], -n0[1] / n0[2]]])
    return Linearization(
        sys=sys,
        attitude=att,
        state_names=names,
        input_names=inputs,
        x0=x0,
        u0=u0,
        eigenvalues=ev[np.lexsort((ev.imag, ev.real))],
        tilt_basis=tb,
        up_axis=n0,
        controllable_attitude=unc.size == 0,
        attitude_uncontrollable=unc,
        residual=residual,
        failed=failed,
        gyro_sign=gyro_sign,
        chart=chart,
        vehicle=vehicle.name,
    )


def linearize_relaxed_hover(
    vehicle: Vehicle, failed=(2, 3, 4), gyro_sign: str = "physical", damping=None, chart: str = "tangent", **kw
) -> Linearization:
    """Solve the relaxed hover (:func:`relaxhover.equilibrium.solve_equilibrium`) and linearise there.

    Parameters
    ----------
    vehicle : Vehicle
        Vehicle parameters.
    failed : iterable of int, default (2, 3, 4)
        1-based motor numbers of the failed rotors.
    gyro_sign : {"physical", "paper"}, default "physical"
        Sign of the rotor gyroscopic moment (docs/model.md §M4).
    damping : float or 3 floats, optional
        Rotational damping Gamma override, N m s/rad.
    chart : {"tangent", "xy"}, default "tangent"
        Coordinates of the up axis (module docstring).
    **kw
        Further keyword arguments of :func:`relaxhover.equilibrium.solve_equilibrium` (``objective``,
        ``thrust_ratios``, ``dense_starts``).

    Returns
    -------
    Linearization
        The linear model about the equilibrium (:func:`linearize`).

    Raises
    ------
    SolverError
        The equilibrium solver found no relaxed hover for this failure set.
    """
    from .equilibrium import solve_equilibrium

    eq = solve_equilibrium(vehicle, failed=tuple(failed), gyro_sign=gyro_sign, damping=damping, **kw)
    if not eq.exists:
        raise SolverError(f"no relaxed hover for failed motors {tuple(failed)}: {eq.reason}")
    return linearize(vehicle, eq, gyro_sign=gyro_sign, damping=damping, chart=chart)


def naive_up_vector_jacobian(omega0) -> np.ndarray:
    """Jacobian of ``n_dot = -Omega x n`` w.r.t. the unconstrained 3-vector n: ``-[Omega_0 x]``.

    Its eigenvalues are ``0, +-j|Omega_0|``; the zero belongs to the norm direction (|n| is conserved),
    which the 2-D chart of :func:`linearize` removes.
    """
    p, q, r = np.asarray(omega0, dtype=float)
    return -np.array([[0.0, -r, q], [r, 0.0, -p], [-q, p, 0.0]])


def reduced_attitude_model(
    vehicle: Vehicle, equilibrium, gyro_sign: str | None = None, damping=None
) -> control.StateSpace:
    """Classic reduced-attitude model of the relaxed hover (Mueller & D'Andrea 2014 style), by hand.

    States ``(p, q, n_x, n_y)``, inputs the thrusts ``T_i`` (N) of the working rotors; the yaw-rate
    perturbation is neglected (``dr = 0``) and the rotor speeds follow the thrusts quasi-statically.
    Derived in closed form (independently of the CasADi model)::

        d Omega_dot/d Omega = I^-1 (-[Omega x] I + [(I Omega) x] - sigma [h x] - diag(Gamma)),  h = sum J_i s_i w_i e_z
        d Omega_dot/d w_i   = I^-1 ((-y_i, x_i, 0) 2 k_i w_i + s_i (K_T^2/R) e_z + sigma J_i s_i Omega x e_z)
        n_dot = n x Omega:  d/d Omega = [n x],   d/dn = -[Omega x],   dn/d(n_x, n_y) = [I_2; -n_x/n_z, -n_y/n_z]

    (the ``e_z`` term of ``d/d w_i`` is the drag torque ``-2 s_i d_i w_i`` plus the rotor-acceleration reaction
    ``-s_i J_i dw_dot_i/dw_i = s_i (K_T^2/R + 2 d_i w_i)``). Inputs: ``dw_i = dT_i / (2 k_i w_i)``.
    Rows/columns ``p, q`` of the first two lines and ``n_x, n_y`` of the kinematics give the 4x4 model.
    For a symmetric vehicle (``I_xx = I_yy = I_T``, ``I_xz = I_yz = 0``) spinning upright about z it is
    Mueller & D'Andrea's form ``p_dot = -(Gamma/I_T) p + a q + ...``, ``q_dot = -a p - (Gamma/I_T) q + ...``,
    ``a = ((I_T - I_z) r + sigma h_z)/I_T``, ``n_x_dot = r n_y - n_z q``, ``n_y_dot = -r n_x + n_z p``.

    Parameters
    ----------
    vehicle : Vehicle
        Vehicle parameters.
    equilibrium : Equilibrium or object
        Needs ``omega_body`` (rad/s, FRD), ``thrust_axis_body`` (unit up axis, FRD, ``n_z != 0``),
        ``rotor_speed`` (rad/s; > 0 for the working rotors) and ``failed`` (1-based); ``gyro_sign`` and
        ``damping`` are taken from it when present.
    gyro_sign : {"physical", "paper"}, optional
        Defaults to ``equilibrium.gyro_sign`` (else ``"physical"``).
    damping : float or 3 floats, optional
        Gamma, N m s/rad; defaults to ``equilibrium.damping`` if finite, else the vehicle's.

    Returns
    -------
    control.StateSpace
        States ``p, q`` (rad/s, FRD) and ``n_x, n_y`` (FRD components of the up axis), inputs the thrusts
        ``T_i`` (N) of the working rotors, all states as outputs.
    """
    import control

    gyro_sign = gyro_sign or getattr(equilibrium, "gyro_sign", "physical")
    sigma = gyro_factor(gyro_sign)
    if damping is not None:
        vehicle = vehicle.with_damping(damping)
    else:
        dmp = np.asarray(getattr(equilibrium, "damping", np.full(3, np.nan)), dtype=float)
        if np.all(np.isfinite(dmp)):
            vehicle = vehicle.with_damping(dmp)
    r_, m = vehicle.rotors, vehicle.motor
    om = np.asarray(equilibrium.omega_body, dtype=float)
    nb = np.asarray(equilibrium.thrust_axis_body, dtype=float)
    w = np.asarray(equilibrium.rotor_speed, dtype=float)
    failed = set(int(f) for f in getattr(equilibrium, "failed", ()))
    work = [i for i in range(vehicle.n_rotors) if i + 1 not in failed]
    inertia = vehicle.inertia
    ii = np.linalg.inv(inertia)

    def skew(v):
        return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])

    h = np.array([0.0, 0.0, float(np.sum(r_.inertia * r_.spin * w))])
    d_om = ii @ (-skew(om) @ inertia + skew(inertia @ om) - sigma * skew(h) - np.diag(vehicle.rotational_damping))
    ez = np.array([0.0, 0.0, 1.0])
    cols = []
    for i in work:
        x_i, y_i = r_.position[i, 0], r_.position[i, 1]
        dq = (
            np.array([-y_i, x_i, 0.0]) * 2 * r_.thrust_coefficient[i] * w[i]
            + r_.spin[i] * m.torque_constant**2 / m.resistance * ez
            + sigma * r_.inertia[i] * r_.spin[i] * np.cross(om, ez)
        )
        cols.append(ii @ dq / (2 * r_.thrust_coefficient[i] * w[i]))
    b_om = np.array(cols).T.reshape(3, len(work))
    dn_dxy = np.array([[1.0, 0.0], [0.0, 1.0], [-nb[0] / nb[2], -nb[1] / nb[2]]])
    kin_om = skew(nb)  # n x Omega  ->  d/dOmega = [n x]
    kin_n = -skew(om) @ dn_dxy
    a = np.zeros((4, 4))
    a[0:2, 0:2] = d_om[0:2, 0:2]
    a[2:4, 0:2] = kin_om[0:2, 0:2]
    a[2:4, 2:4] = kin_n[0:2]
    b = np.zeros((4, len(work)))
    b[0:2] = b_om[0:2]
    return control.ss(
        a,
        b,
        np.eye(4),
        0.0,
        states=["p", "q", "n_x", "n_y"],
        inputs=[f"T{i + 1}" for i in work],
        outputs=["p", "q", "n_x", "n_y"],
        name="reduced_attitude",
    )
