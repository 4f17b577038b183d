"""CasADi plant model of a multirotor with duty-cycle inputs (docs/model.md §M1-§M12).

State vector ``x`` (``13 + n`` entries, documented order, see :class:`StateLayout`):

====================  =====  ==========================================================
block                 size   meaning (frame, unit)
====================  =====  ==========================================================
``velocity_body``     3      V_Kb, CG velocity w.r.t. ground in FRD body axes, m/s
``omega_body``        3      Omega_b = [p, q, r], body rates w.r.t. NED in FRD, rad/s
``quaternion_bg``     4      q_bg = [q0, q1, q2, q3], scalar first; ``v_b = M_bg v_g``
``position_ned``      3      s_g = [x, y, z] NED (z positive down), m
``rotor_speed``       n      w_i >= 0, rotor speed magnitude, rad/s (motor order)
====================  =====  ==========================================================

Input ``u`` (n): motor duty cycles (dimensionless). The plant does not saturate ``u``.

Equations (paper Eqs. 1-9, docs/model.md §M3-§M7)::

    T_i    = k_i w_i^2                      tau_i = d_i w_i^2
    w_dot_i = (K_T/(R J_i)) (u_i V_bat - K_T w_i) - tau_i / J_i                (Eq. 7)
    F_b    = -(sum_i T_i) e_z                                                   (Eq. 8)
    Q_b    = sum_i r_i x (-T_i e_z) - sum_i s_i tau_i e_z - sum_i s_i J_i w_dot_i e_z
             + sigma * Omega x h - diag(Gamma) Omega,   h = sum_i J_i s_i w_i e_z   (Eq. 9)
    Omega_dot = I^-1 (Q_b - Omega x I Omega)
    V_dot  = F_b/m + M_bg [0, 0, g] - Omega x V
    q_dot  = 0.5 Omega(Omega) q_hat + (1 - q.q) q_hat
    s_dot  = M_bg^T V

with ``s_i = spin_i`` and ``sigma = -1`` for ``gyro_sign="physical"`` (the rigid-body law) or
``sigma = +1`` for ``gyro_sign="paper"`` (the sign of the code behind the published figures,
docs/model.md §M4). Air density is constant (rho/1.225 = 1); body aerodynamics
are not modelled (docs/model.md §M10, off for ``minnie``).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .errors import InputError
from .frames import dcm_from_quat, quat_rate_matrix
from .jit import rk4_interval
from .parameters import PARAMETER_FACTORS, scaled_vehicle
from .vehicle import Vehicle

__all__ = [
    "GYRO_SIGNS",
    "StateLayout",
    "Plant",
    "gyro_factor",
    "rotor_speed_rate",
    "body_wrench",
    "rotational_dynamics",
    "state_derivative",
    "steady_duty",
    "effective_rotor_inertia",
    "ParametricPlant",
]

GYRO_SIGNS = ("physical", "paper")
E_Z = ca.DM([0.0, 0.0, 1.0])


def gyro_factor(gyro_sign: str) -> float:
    """Sign sigma of the ``Omega x h`` term: -1 for ``"physical"``, +1 for ``"paper"``."""
    if gyro_sign not in GYRO_SIGNS:
        raise InputError(f"gyro sign must be one of {', '.join(GYRO_SIGNS)}, got {gyro_sign!r}")
    return -1.0 if gyro_sign == "physical" else 1.0


@dataclass(frozen=True)
class StateLayout:
    """Index layout of the plant state for ``n`` rotors."""

    n_rotors: int

    velocity_body = slice(0, 3)
    omega_body = slice(3, 6)
    quaternion_bg = slice(6, 10)
    position_ned = slice(10, 13)

    @property
    def rotor_speed(self) -> slice:
        """Slice of the rotor speeds in the state, rad/s (one per rotor)."""
        return slice(13, 13 + self.n_rotors)

    @property
    def nx(self) -> int:
        """State dimension: 13 rigid-body states plus one speed per rotor."""
        return 13 + self.n_rotors

    @property
    def names(self) -> list[str]:
        """State names in order: FRD body velocity, FRD body rates, quaternion, NED position, rotor speeds."""
        return ["u_b", "v_b", "w_b", "p", "q", "r", "q0", "q1", "q2", "q3", "x_ned", "y_ned", "z_ned"] + [
            f"w_rotor{i + 1}" for i in range(self.n_rotors)
        ]


def _times(a, factors):
    """Multiply ``a`` element-wise by the given factors (``None`` = 1: no operation, the same expression)."""
    if factors is None or all(f is None for f in factors):
        return a
    return ca.vertcat(*[a[i] if f is None else a[i] * f for i, f in enumerate(factors)])


def _by(factor, a):
    """``factor * a``, or ``a`` itself for ``factor`` None (the nominal plant: the same expression)."""
    return a if factor is None else factor * a


def effective_rotor_inertia(vehicle: Vehicle, attached=None):
    """Rotor inertia about the spin axis, kg m^2: ``J_b + a (J - J_b)`` per rotor with attached fraction ``a``.

    ``attached``: per-rotor fraction of the propeller still on the motor (failure mode ``prop-loss``,
    :func:`relaxhover.failures.failure_effects`); ``None`` entries are 1 (``J`` itself).

    Parameters
    ----------
    vehicle : Vehicle
        Supplies ``rotors.inertia`` (J) and ``rotors.bell_inertia`` (J_b), kg m^2.
    attached : sequence of n expressions or None, optional
        Attached-propeller fraction ``a`` per rotor (numbers or CasADi expressions in [0, 1]); ``None`` (or
        all entries ``None``) = 1 everywhere.

    Returns
    -------
    casadi DM or expression, (n,)
        Effective rotor inertia per rotor, kg m^2.
    """
    j = ca.DM(vehicle.rotors.inertia)
    if attached is None or all(a is None for a in attached):
        return j
    jb = vehicle.rotors.bell_inertia
    full = vehicle.rotors.inertia
    return ca.vertcat(*[j[i] if a is None else jb[i] + a * (full[i] - jb[i]) for i, a in enumerate(attached)])


def rotor_speed_rate(vehicle: Vehicle, w, u, torque=None, attached=None, factors=None):
    """Rotor acceleration ``w_dot`` (rad/s^2) from the DC-motor law, paper Eq. (7).

    ``J_i w_dot_i = c_i (K_T/R)(u_i V_bat - K_T w_i) - a_i d_i w_i^2 - b_f w_i`` with the motor-torque factor
    ``c_i`` and the attached-propeller fraction ``a_i`` of a failed rotor (docs/model.md §M11; both 1 for a
    working rotor) and the bearing friction ``b_f`` (``motor.friction``, usually 0).

    Parameters
    ----------
    vehicle : Vehicle
        Motor constants (``motor``) and rotor drag and inertia (``rotors``).
    w : casadi or array, (n,)
        Rotor speeds, rad/s.
    u : casadi or array, (n,)
        Duty cycles applied to the motors (dimensionless).
    torque, attached : sequence of n expressions or None, optional
        ``c_i`` and ``a_i`` (:func:`relaxhover.failures.failure_effects`); ``None`` = 1 everywhere.
    factors : mapping, optional
        Relative factors of the parameters by :data:`PARAMETER_FACTORS` name (numbers or symbols; the
        uncertain plant of :class:`ParametricPlant`); a missing name is the nominal value itself.

    Returns
    -------
    casadi expression, (n,)
        Rotor accelerations ``w_dot``, rad/s^2.
    """
    f = dict(factors or {})
    m, r = vehicle.motor, vehicle.rotors
    kt = _by(f.get("torque_constant"), m.torque_constant)
    res = _by(f.get("resistance"), m.resistance)
    vb = _by(f.get("battery_voltage"), m.battery_voltage)
    j = effective_rotor_inertia(vehicle, attached)
    if f.get("rotor_inertia") is not None:
        j = j * f["rotor_inertia"]
    d = ca.DM(r.drag_coefficient)
    if f.get("drag_coefficient") is not None:
        d = d * f["drag_coefficient"]
    tau = _times(d * w**2, attached)
    rate = _times((kt / res) * (u * vb - kt * w), torque) / j - tau / j
    if m.friction:
        rate = rate - m.friction * w / j
    return rate


def body_wrench(
    vehicle: Vehicle,
    omega,
    w,
    w_dot,
    gyro_sign: str = "physical",
    sigma=None,
    attached=None,
    factors=None,
    damping=None,
):
    """Rotor force and moment plus rotational damping in the body frame (paper Eqs. 8-9).

    Parameters
    ----------
    vehicle : Vehicle
        Vehicle parameters (rotor geometry and coefficients, inertia, damping; SI units, FRD).
    omega : (3,) body rates, rad/s (FRD)
    w : (n,) rotor speeds, rad/s
    w_dot : (n,) rotor accelerations, rad/s^2 (reaction torque ``-s_i J_i w_dot_i e_z``)
    gyro_sign : {"physical", "paper"}
        Sign of the rotor gyroscopic moment (docs/model.md §M4).
    sigma : float or casadi symbol, optional
        Overrides the gyro factor of ``gyro_sign`` (-1 physical, +1 paper); intermediate or symbolic
        values allow a continuation in the gyro factor between the two signs.
    attached : sequence of n expressions or None, optional
        Attached-propeller fraction per rotor (failure mode ``prop-loss``): thrust, drag and the
        propeller's inertia scale with it; ``None`` = 1 everywhere.
    factors : mapping, optional
        Relative factors ``thrust_coefficient``, ``drag_coefficient`` and ``rotor_inertia`` (numbers or
        symbols, see :func:`rotor_speed_rate`); they multiply the nominal sums.
    damping : (3,) expression, optional
        Gamma per body axis, N m s/rad (a symbol of :class:`ParametricPlant`); default the vehicle's.

    Returns
    -------
    force_b : (3,) N, FRD
    moment_b : (3,) N m, FRD (about the CG)
    """
    f = dict(factors or {})
    f_k, f_d, f_j = f.get("thrust_coefficient"), f.get("drag_coefficient"), f.get("rotor_inertia")
    sigma = gyro_factor(gyro_sign) if sigma is None else sigma
    r = vehicle.rotors
    pos = ca.DM(r.position)
    k = ca.DM(r.thrust_coefficient)
    d = ca.DM(r.drag_coefficient)
    j = effective_rotor_inertia(vehicle, attached)
    s = ca.DM(r.spin)
    thrust = _times(k * w**2, attached)
    tau = _times(d * w**2, attached)
    force = -_by(f_k, ca.sum1(thrust)) * E_Z
    # sum_i r_i x (-T_i e_z) = (-y_i T_i, x_i T_i, 0)
    m_thrust = _by(f_k, ca.vertcat(-ca.dot(pos[:, 1], thrust), ca.dot(pos[:, 0], thrust), 0))
    yaw = -_by(f_d, ca.dot(s, tau)) - _by(f_j, ca.dot(s * j, w_dot))
    h = _by(f_j, ca.dot(s * j, w)) * E_Z
    gamma = ca.DM(vehicle.rotational_damping) if damping is None else damping
    moment = m_thrust + yaw * E_Z + sigma * ca.cross(omega, h) - gamma * omega
    return force, moment


def rotational_dynamics(
    vehicle: Vehicle,
    omega,
    w,
    u,
    gyro_sign: str = "physical",
    sigma=None,
    torque=None,
    attached=None,
    factors=None,
    damping=None,
):
    """Euler's equations with the rotor wrench, and the motor law (paper Eqs. 7-9).

    Parameters
    ----------
    vehicle : Vehicle
        Vehicle parameters (rotor geometry and coefficients, inertia, damping; SI units, FRD).
    omega : (3,) body rates, rad/s (FRD)
    w : (n,) rotor speeds, rad/s
    u : (n,) duty cycles applied to the motors
    gyro_sign, sigma : see :func:`body_wrench`
    torque, attached : per-rotor failure factors, see :func:`rotor_speed_rate`
    factors : mapping, optional
        Relative parameter factors by :data:`PARAMETER_FACTORS` name (:class:`ParametricPlant`); the
        inertia becomes ``D I D`` with ``D = diag(sqrt(f_x), sqrt(f_y), sqrt(f_z))``.
    damping : (3,) expression, optional
        Gamma per body axis, N m s/rad; default the vehicle's.

    Returns
    -------
    omega_dot : (3,) rad/s^2, FRD
    w_dot : (n,) rad/s^2
    force_b : (3,) N, FRD (rotor force, for the translational equations)

    Notes
    -----
    None of these depend on the attitude, velocity or position: body rates and rotor speeds form a
    closed subsystem (used by :mod:`analysis.spinup.family` and :mod:`analysis.certificate`).
    """
    w_dot = rotor_speed_rate(vehicle, w, u, torque, attached, factors)
    force, moment = body_wrench(vehicle, omega, w, w_dot, gyro_sign, sigma, attached, factors, damping)
    inertia = ca.DM(vehicle.inertia)
    f = dict(factors or {})
    axes = (f.get("inertia_x"), f.get("inertia_y"), f.get("inertia_z"))
    if all(a is None for a in axes):
        omega_dot = ca.solve(inertia, moment - ca.cross(omega, ca.mtimes(inertia, omega)))
    else:
        # I' = D I D: I' om = D (I (D om)), I'^-1 b = D^-1 I^-1 (D^-1 b) (exact for D = 1)
        dsq = ca.sqrt(ca.vertcat(*[1.0 if a is None else a for a in axes]))
        i_om = dsq * ca.mtimes(inertia, dsq * omega)
        omega_dot = ca.solve(inertia, (moment - ca.cross(omega, i_om)) / dsq) / dsq
    return omega_dot, w_dot, force


def state_derivative(vehicle: Vehicle, x, u, sigma, torque=None, attached=None, factors=None, damping=None):
    """Return the state derivative of docs/model.md (paper Eqs. 1-9), the one expression set of every plant.

    Parameters
    ----------
    vehicle : Vehicle
        Vehicle parameters (SI units, FRD body frame).
    x : (13 + n,) expression
        State, :class:`StateLayout` order.
    u : (n,) expression
        Duty at the motors.
    sigma : float or expression
        Gyro factor (-1 physical, +1 paper).
    torque, attached : per-rotor failure factors, see :func:`rotor_speed_rate`
    factors, damping : see :func:`rotational_dynamics` (``mass`` scales the mass)

    Returns
    -------
    casadi expression (13 + n,)
        ``[V_dot, Omega_dot, q_dot, s_dot, w_dot]``.
    """
    lay = StateLayout(vehicle.n_rotors)
    v = x[lay.velocity_body]
    om = x[lay.omega_body]
    q = x[lay.quaternion_bg]
    w = x[lay.rotor_speed]
    om_dot, w_dot, force = rotational_dynamics(
        vehicle, om, w, u, sigma=sigma, torque=torque, attached=attached, factors=factors, damping=damping
    )
    m_bg = dcm_from_quat(q)
    mass = _by(dict(factors or {}).get("mass"), vehicle.mass)
    v_dot = force / mass + ca.mtimes(m_bg, ca.vertcat(0, 0, vehicle.gravity)) - ca.cross(om, v)
    qn = q / ca.norm_2(q)
    q_dot = 0.5 * ca.mtimes(quat_rate_matrix(om), qn) + (1 - ca.dot(q, q)) * qn
    s_dot = ca.mtimes(m_bg.T, v)
    return ca.vertcat(v_dot, om_dot, q_dot, s_dot, w_dot)


def steady_duty(vehicle: Vehicle, w):
    """Duty cycle that holds rotor speed ``w`` (rad/s) constant (Eq. 7 with w_dot = 0).

    ``w``: numbers (array, rotors along the first axis; returns an ndarray) or an (n,) CasADi expression.

    Parameters
    ----------
    vehicle : Vehicle
        Motor constants (``motor``) and rotor drag coefficients (``rotors.drag_coefficient``).
    w : array or casadi SX/MX, (n, ...)
        Rotor speeds, rad/s.

    Returns
    -------
    ndarray or casadi expression, shape of ``w``
        Steady duty cycle per rotor (dimensionless; not clipped to the motor's duty limits).
    """
    m = vehicle.motor
    d = vehicle.rotors.drag_coefficient
    if isinstance(w, ca.SX | ca.MX):
        d = ca.DM(d)
    else:
        w = np.asarray(w, dtype=float)
    if m.friction:
        return (m.torque_constant * w + m.resistance * (d * w**2 + m.friction * w) / m.torque_constant) / (
            m.battery_voltage
        )
    return (m.torque_constant * w + m.resistance * d * w**2 / m.torque_constant) / m.battery_voltage


class Plant:
    """Continuous-time plant ``x_dot = f(x, u)`` as CasADi SX Functions.

    Parameters
    ----------
    vehicle : Vehicle
        Vehicle parameters (SI units, FRD body frame).
    gyro_sign : {"physical", "paper"}, default "physical"
        Sign of the rotor gyroscopic moment (docs/model.md §M4).
    damping : float or 3 floats, optional
        Overrides ``vehicle.rotational_damping`` (N m s/rad) without editing the file.
    failed_modes : mapping motor -> mode, optional
        Rotors that are failed throughout (1-based motor number -> ``brake``, ``coast`` or ``prop-loss``,
        docs/model.md §M11): a coasting rotor has no motor torque, a rotor that lost its propeller no thrust
        and drag and only its bell's inertia. Their duty is the caller's (0 for a failed motor). Default:
        every rotor healthy.

    Attributes
    ----------
    f : casadi.Function
        ``f(x[13+n], u[n]) -> xdot``.
    layout : StateLayout
    failed_modes : tuple
        Per rotor (0-based), the failure mode or None for a healthy rotor.
    """

    def __init__(self, vehicle: Vehicle, gyro_sign: str = "physical", damping=None, failed_modes=None):
        from .failures import parse_failure_mode

        gyro_factor(gyro_sign)
        if damping is not None:
            vehicle = vehicle.with_damping(damping)
        self.vehicle = vehicle
        self.gyro_sign = gyro_sign
        self.layout = StateLayout(vehicle.n_rotors)
        modes = [None] * vehicle.n_rotors
        for motor, mode in dict(failed_modes or {}).items():
            if not 1 <= int(motor) <= vehicle.n_rotors:
                raise InputError(f"failed motor {motor}: the vehicle has motors 1..{vehicle.n_rotors}")
            modes[int(motor) - 1] = parse_failure_mode(mode)
        self.failed_modes = tuple(modes)
        x = ca.SX.sym("x", self.layout.nx)
        u = ca.SX.sym("u", self.n_rotors)
        self.f = ca.Function("f", [x, u], [self.xdot(x, u)], ["x", "u"], ["xdot"])

    @property
    def n_rotors(self) -> int:
        """Rotor count of the vehicle (failed rotors included)."""
        return self.vehicle.n_rotors

    @property
    def nx(self) -> int:
        """State dimension (see :class:`StateLayout`)."""
        return self.layout.nx

    def xdot(self, x, u):
        """Symbolic state derivative (works with SX and MX), :func:`state_derivative`.

        Parameters
        ----------
        x : casadi SX/MX, (13 + n,)
            Plant state, :class:`StateLayout` order (FRD body velocity and rates, ``q_bg``, NED position, rotor
            speeds; SI units).
        u : casadi SX/MX, (n,)
            Duty cycles at the motors (dimensionless; a failed motor's duty is the caller's).

        Returns
        -------
        casadi SX/MX, (13 + n,)
            ``x_dot`` in the same order and units per second.
        """
        torque = [0.0 if m == "coast" else None for m in self.failed_modes]
        attached = [0.0 if m == "prop-loss" else None for m in self.failed_modes]
        return state_derivative(self.vehicle, x, u, gyro_factor(self.gyro_sign), torque, attached)

    def heun(self, h: float, substeps: int = 1) -> ca.Function:
        """Explicit Heun (ode2) step map ``F(x, u) -> x_next`` over ``h`` seconds.

        Parameters
        ----------
        h : float
            Step length, s (``substeps`` Heun steps of ``h/substeps`` each, input held).
        substeps : int, default 1
            Number of Heun steps within ``h`` (>= 1).

        Returns
        -------
        casadi.Function
            ``heun(x[13+n], u[n]) -> x_next``, the state ``h`` seconds later.
        """
        if not h > 0 or substeps < 1:
            raise InputError("Heun step needs h > 0 and substeps >= 1")
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.n_rotors)
        dt = h / substeps
        xk = x
        for _ in range(substeps):
            k1 = self.xdot(xk, u)
            k2 = self.xdot(xk + dt * k1, u)
            xk = xk + 0.5 * dt * (k1 + k2)
        return ca.Function("heun", [x, u], [xk], ["x", "u"], ["x_next"])

    def rk4(self, h: float, substeps: int = 1) -> ca.Function:
        """Classical Runge-Kutta step map ``F(x, u) -> x_next`` (input held; :func:`relaxhover.jit.rk4_interval`).

        Parameters
        ----------
        h : float
            Step length, s.
        substeps : int, default 1
            Number of RK4 steps of ``h/substeps`` each within ``h``.

        Returns
        -------
        casadi.Function
            ``rk4(x[13+n], u[n]) -> x_next``, the state ``h`` seconds later.
        """
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.n_rotors)
        xk = rk4_interval(self.xdot, x, u, h, substeps)
        return ca.Function("rk4", [x, u], [xk], ["x", "u"], ["x_next"])

    def thrust_axis_ned(self, x):
        """Rotor thrust direction (-z_b) in NED for a state ``x`` (NumPy, (nx,) or (N, nx))."""
        from .frames import dcm_from_quat_np

        q = np.asarray(x)[..., self.layout.quaternion_bg]
        m = dcm_from_quat_np(q)
        return -np.swapaxes(m, -1, -2)[..., :, 2]


class ParametricPlant:
    """The plant of :class:`Plant` with the gyro sign, damping and relative parameter factors as inputs.

    The parameter vector ``theta`` (size :attr:`n_theta`) is
    ``[sigma, Gamma_x, Gamma_y, Gamma_z, f_1 .. f_10]``: the gyro factor (-1 physical, +1 paper), the
    rotational damping (N m s/rad) and the relative factors of :data:`PARAMETER_FACTORS` (inertia as in
    :func:`scaled_vehicle`). Both plants are :func:`state_derivative`; with the nominal ``theta`` (factors 1)
    the state derivative equals ``Plant.xdot`` to rounding.

    Parameters
    ----------
    vehicle : Vehicle
        Nominal vehicle.
    failure_modes : tuple of str, optional
        Per-motor failure mode (:func:`relaxhover.failures.failure_modes`), a structural choice: with every
        motor ``brake`` (the default) the failure factors act through the duty alone (the caller applies
        ``u f^2``, paper Eq. 7 unchanged); otherwise :meth:`xdot` takes the failure factors and applies the
        duty factor, motor-torque factor and attached-propeller fraction of
        :func:`relaxhover.failures.failure_effects`.
    """

    n_theta = 4 + len(PARAMETER_FACTORS)

    def __init__(self, vehicle: Vehicle, failure_modes=None):
        from .failures import DEFAULT_FAILURE_MODE, parse_failure_mode

        self.vehicle = vehicle
        self.layout = StateLayout(vehicle.n_rotors)
        modes = failure_modes or (DEFAULT_FAILURE_MODE,) * vehicle.n_rotors
        if len(modes) != vehicle.n_rotors:
            raise InputError(f"failure_modes needs one mode per rotor ({vehicle.n_rotors}), got {len(modes)}")
        self.failure_modes = tuple(parse_failure_mode(m) for m in modes)

    @property
    def mode_dependent(self) -> bool:
        """True if some rotor's failure mode is not ``brake`` (the plant then takes the failure factors)."""
        return any(m != "brake" for m in self.failure_modes)

    def applied_duty(self, u_cmd, factor):
        """Duty at the motors for the commanded duty and the failure factors (``u f^2``; ``u`` after prop-loss).

        Parameters
        ----------
        u_cmd : casadi expression or array, (n,)
            Duty cycles commanded by the controller (dimensionless).
        factor : casadi expression or array, (n,)
            Failure factors ``f_i`` in [0, 1] (1 = healthy; :mod:`relaxhover.failures`).

        Returns
        -------
        casadi expression or array, (n,)
            Duty cycles at the motors.
        """
        if not self.mode_dependent:
            return u_cmd * factor**2
        from .failures import failure_effects

        duty, _, _ = failure_effects(self.failure_modes, factor)
        return _times(u_cmd, duty)

    @property
    def n_rotors(self) -> int:
        """Number of rotors."""
        return self.vehicle.n_rotors

    @property
    def nx(self) -> int:
        """State size, 13 + n."""
        return self.layout.nx

    def theta(self, gyro_sign: str = "physical", damping=None, factors=None) -> np.ndarray:
        """Numeric parameter vector (validated); ``damping`` None = the vehicle's.

        Parameters
        ----------
        gyro_sign : {"physical", "paper"}, default "physical"
            Sign of the rotor gyroscopic moment (docs/model.md §M4), gives ``sigma``.
        damping : float or 3 floats, optional
            Rotational damping Gamma per FRD body axis, N m s/rad; default the vehicle's.
        factors : mapping, optional
            Relative parameter factors by :data:`PARAMETER_FACTORS` name (dimensionless); a missing name is 1.

        Returns
        -------
        ndarray, (n_theta,)
            ``[sigma, Gamma_x, Gamma_y, Gamma_z, f_1 .. f_10]``.
        """
        sigma = gyro_factor(gyro_sign)
        veh = self.vehicle if damping is None else self.vehicle.with_damping(damping)
        scaled_vehicle(veh, factors)  # validates the names and values
        f = dict.fromkeys(PARAMETER_FACTORS, 1.0)
        f.update({k: float(v) for k, v in dict(factors or {}).items()})
        return np.array([sigma, *veh.rotational_damping, *(f[k] for k in PARAMETER_FACTORS)])

    def xdot(self, x, u, theta, factor=None):
        """Symbolic state derivative with parameters ``theta`` (SX or MX), :func:`state_derivative`.

        ``u`` is the duty at the motors (:meth:`applied_duty`); ``factor`` the failure factors, needed when
        :attr:`mode_dependent` (coast: motor torque times ``f^2``; prop-loss: thrust, drag and the propeller's
        inertia times ``f^2``).

        Parameters
        ----------
        x : casadi SX/MX, (13 + n,)
            Plant state, :class:`StateLayout` order (SI units, FRD body / NED world).
        u : casadi SX/MX, (n,)
            Duty cycles at the motors (dimensionless).
        theta : casadi SX/MX or array, (n_theta,)
            Parameter vector (:meth:`theta`).
        factor : casadi SX/MX, (n,), optional
            Failure factors ``f_i`` in [0, 1]; required when :attr:`mode_dependent`.

        Returns
        -------
        casadi SX/MX, (13 + n,)
            ``x_dot`` in :class:`StateLayout` order.
        """
        torque = attached = None
        if self.mode_dependent:
            from .failures import failure_effects

            if factor is None:
                raise ValueError("this plant's failure modes need the failure factors")
            _, torque, attached = failure_effects(self.failure_modes, factor)
        fac = {name: theta[4 + i] for i, name in enumerate(PARAMETER_FACTORS)}
        return state_derivative(self.vehicle, x, u, theta[0], torque, attached, fac, theta[1:4])

    def specific_force(self, x, theta, factor=None):
        """Specific force ``F_b / m`` (m/s^2, FRD), symbolic.

        The rotor force over the mass: what an accelerometer at the CG measures (body aerodynamics are not
        modelled). ``factor``: the failure factors, needed when :attr:`mode_dependent` (a lost propeller
        gives no thrust).

        Parameters
        ----------
        x : casadi SX/MX, (13 + n,)
            Plant state, :class:`StateLayout` order (only the rotor speeds, rad/s, enter).
        theta : casadi SX/MX or array, (n_theta,)
            Parameter vector (:meth:`theta`; the thrust-coefficient and mass factors enter).
        factor : casadi SX/MX, (n,), optional
            Failure factors ``f_i`` in [0, 1]; required when :attr:`mode_dependent`.

        Returns
        -------
        casadi SX/MX, (3,)
            Specific force, m/s^2, FRD body axes.
        """
        veh, lay = self.vehicle, self.layout
        attached = None
        if self.mode_dependent:
            from .failures import failure_effects

            if factor is None:
                raise ValueError("this plant's failure modes need the failure factors")
            _, _, attached = failure_effects(self.failure_modes, factor)
        f_k = theta[4 + PARAMETER_FACTORS.index("thrust_coefficient")]
        f_m = theta[4 + PARAMETER_FACTORS.index("mass")]
        w = x[lay.rotor_speed]
        force = -(f_k * ca.sum1(_times(ca.DM(veh.rotors.thrust_coefficient) * w**2, attached))) * E_Z
        return force / (veh.mass * f_m)

    #: rad/s: rotor speeds below this are set to 0 after a step (see :meth:`heun_expr`).
    rotor_speed_floor = 1e-100

    def heun_expr(self, x, u, theta, h: float, factor=None):
        """One explicit Heun (ode2) step of ``h`` seconds as an expression (input held).

        A failed rotor spins down exponentially; its speed would underflow into subnormal numbers after
        about ten seconds and stay there (a subnormal times a factor close to 1 rounds to itself), which
        slows every floating-point operation that touches it. Speeds below :attr:`rotor_speed_floor`
        (physically zero) are therefore set to exactly 0. Their thrust and torque (below 1e-200 N) vanish
        against those of the working rotors in double precision, so the other states are unchanged.

        Parameters
        ----------
        x : casadi SX/MX, (13 + n,)
            Plant state at the start of the step, :class:`StateLayout` order.
        u : casadi SX/MX, (n,)
            Duty cycles at the motors, held over the step (dimensionless).
        theta : casadi SX/MX or array, (n_theta,)
            Parameter vector (:meth:`theta`).
        h : float
            Step length, s.
        factor : casadi SX/MX, (n,), optional
            Failure factors ``f_i`` in [0, 1], held over the step; required when :attr:`mode_dependent`.

        Returns
        -------
        casadi SX/MX, (13 + n,)
            The state ``h`` seconds later.
        """
        k1 = self.xdot(x, u, theta, factor)
        k2 = self.xdot(x + h * k1, u, theta, factor)
        xn = x + 0.5 * h * (k1 + k2)
        lay = self.layout
        w = xn[lay.rotor_speed]
        w = ca.if_else(ca.fabs(w) < self.rotor_speed_floor, 0.0, w)
        return ca.vertcat(xn[: lay.rotor_speed.start], w)
