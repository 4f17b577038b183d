"""The rotational subsystem after a rotor failure as a polynomial system, its start states and its domain.

After the failure the body rates ``Omega_b = (p, q, r)`` (FRD, rad/s) and the rotor speeds ``w_1 .. w_n``
(rad/s) form a closed system of degree 2, affine in the duty ``u`` of the one working rotor
(:func:`relaxhover.plant.rotational_dynamics`; attitude, velocity and position do not enter). The failed
rotors follow their failure mode (docs/model.md §M11) at duty 0. In the scaled state ``y = x / scale``::

    y_dot = F(y) + u G(y)

:func:`rate_system` extracts ``F`` and ``G`` from the plant's CasADi expressions (value, gradient and
Hessian at the origin, exact for a quadratic, checked at random points). :func:`start_state` gives the
state at the failure (from hover, after a delay of the third failure in the passive closed loop, from a
relaxed hover, or a given state), :func:`invariant_domain` a compact forward-invariant set that contains
every trajectory (docs/certificate.md, condition 4).
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np

from relaxhover.errors import InputError
from relaxhover.failures import parse_failure_mode
from relaxhover.plant import gyro_factor, rotational_dynamics
from relaxhover.vehicle import Vehicle, load_vehicle

from .polynomial import Polynomial

__all__ = [
    "TARGET_FRACTION",
    "RateSystem",
    "rate_system",
    "StartState",
    "third_motor",
    "start_state",
    "Domain",
    "invariant_domain",
]

#: Radius of the target ball: this fraction of ``|Omega*|`` (rates) and of ``w*`` (working rotor).
TARGET_FRACTION = 0.2


@dataclasses.dataclass(frozen=True, eq=False)
class RateSystem:
    """The rates subsystem after a failure, in scaled variables (module docstring).

    Attributes
    ----------
    vehicle : Vehicle
        With the damping applied.
    gyro_sign : str
    failure_mode : str
    failed : tuple of int
        1-based failed motors.
    working : int
        1-based working motor.
    states : tuple of str
        ``p, q, r, w1 .. wn``.
    scale : (3 + n,) ndarray
        SI value of one scaled unit: ``|Omega*|`` for the rates, ``w*`` for the working rotor, the hover
        speed for the failed rotors.
    drift, input : list of Polynomial
        ``F`` and ``G`` per state, 1/s.
    omega_star : (3,) ndarray
        Relaxed-hover body rates, rad/s (FRD).
    w_star : float
        Relaxed-hover speed of the working rotor, rad/s.
    u_star : float
        Its duty.
    duty_min, duty_max : float
    """

    vehicle: Vehicle
    gyro_sign: str
    failure_mode: str
    failed: tuple
    working: int
    states: tuple
    scale: np.ndarray
    drift: list
    input: list
    omega_star: np.ndarray
    w_star: float
    u_star: float
    duty_min: float
    duty_max: float

    @property
    def n(self) -> int:
        """Number of states (3 rates and one speed per rotor)."""
        return len(self.states)

    @property
    def target_center(self) -> np.ndarray:
        """Target centre, SI: the relaxed-hover rates and working-rotor speed (failed rotors at rest)."""
        x = np.zeros(self.n)
        x[:3] = self.omega_star
        x[2 + self.working] = self.w_star
        return x

    @property
    def target_radius(self) -> float:
        """Radius of the target ball in scaled units (:data:`TARGET_FRACTION` of ``|Omega*|`` and ``w*``)."""
        return TARGET_FRACTION

    @property
    def target_states(self) -> tuple:
        """States in the target distance: the rates and the working rotor (the failed rotors are free)."""
        return (0, 1, 2, 2 + self.working)

    def field(self, u: float) -> list:
        """``F + u G`` as polynomials in ``y``, 1/s."""
        return [f + g * float(u) for f, g in zip(self.drift, self.input, strict=True)]

    def rhs(self, x, u) -> np.ndarray:
        """``x_dot`` in SI for states ``x`` ((N, n), SI) and duties ``u`` (scalar or (N,)), NumPy: (N, n).

        Parameters
        ----------
        x : (n,) or (N, n) array_like
            States: ``p, q, r`` (rad/s, FRD body axes) and the rotor speeds (rad/s).
        u : float or (N,) array_like
            Duty of the working rotor (dimensionless).

        Returns
        -------
        (N, n) ndarray
            ``x_dot``: rad/s^2 for the rates and the rotor speeds.
        """
        y = np.atleast_2d(np.asarray(x, dtype=float)) / self.scale
        u = np.asarray(u, dtype=float).reshape(-1, 1)
        f = np.stack([p(y) for p in self.drift], axis=1)
        g = np.stack([p(y) for p in self.input], axis=1)
        return (f + u * g) * self.scale


def _polynomial_of(expr_fn: ca.Function, n: int, rng: np.random.Generator, scale: np.ndarray) -> list:
    """Quadratic polynomials (in ``y``) of the outputs of ``expr_fn(y)``, checked at random points."""
    y = ca.SX.sym("y", n)
    e = expr_fn(y)
    jac = ca.jacobian(e, y)
    f0 = ca.Function("f0", [y], [e, jac])
    val, grad = (np.array(v, dtype=float) for v in f0(np.zeros(n)))
    polys = []
    for i in range(e.shape[0]):
        hess = np.array(ca.Function("h", [y], [ca.hessian(e[i], y)[0]])(np.zeros(n)), dtype=float)
        terms = {(0,) * n: val[i, 0]}
        for a in range(n):
            ea = [0] * n
            ea[a] = 1
            terms[tuple(ea)] = terms.get(tuple(ea), 0.0) + grad[i, a]
            for b in range(a, n):
                eb = [0] * n
                eb[a] += 1
                eb[b] += 1
                c = hess[a, b] if a != b else 0.5 * hess[a, a]
                terms[tuple(eb)] = terms.get(tuple(eb), 0.0) + c
        polys.append(Polynomial(n, terms))
    # the system is quadratic: the polynomials must reproduce the expressions everywhere
    pts = rng.uniform(-3.0, 3.0, size=(20, n))
    ref = np.array(ca.Function("e", [y], [e]).map(len(pts))(pts.T), dtype=float).T
    got = np.stack([p(pts) for p in polys], axis=1)
    if not np.allclose(got, ref, rtol=1e-9, atol=1e-9 * max(1.0, float(np.max(np.abs(ref))))):
        raise RuntimeError("the rates subsystem is not quadratic in the state")
    return polys


def rate_system(
    vehicle="minnie",
    failed=(2, 3, 4),
    gyro_sign: str = "physical",
    damping=None,
    failure_mode: str = "brake",
) -> RateSystem:
    """Build the scaled polynomial rates subsystem of one working rotor.

    Parameters
    ----------
    vehicle : Vehicle or str
        Vehicle or bundled name.
    failed : tuple of int
        1-based failed motors: all but one.
    gyro_sign : {"physical", "paper"}
        Sign of the gyroscopic moment of the rotors (docs/model.md §M4).
    damping : float or 3 floats, optional
        Gamma override about the FRD body axes, N m s/rad.
    failure_mode : {"brake", "coast", "prop-loss"}
        What the failed rotors do (docs/model.md §M11); their duty is 0.

    Returns
    -------
    RateSystem
        ``F`` and ``G`` in the scaled state, the scale, the relaxed hover and the duty range.

    Raises
    ------
    InputError
        Not exactly one working rotor, or no feasible relaxed hover.
    """
    from relaxhover.equilibrium import solve_equilibrium

    veh = load_vehicle(vehicle)
    if damping is not None:
        veh = veh.with_damping(damping)
    sigma = gyro_factor(gyro_sign)
    mode = parse_failure_mode(failure_mode)
    n = veh.n_rotors
    failed = tuple(sorted({int(m) for m in failed}))
    if any(not 1 <= m <= n for m in failed):
        raise InputError(f"failed motors {list(failed)}: the vehicle has motors 1..{n}")
    working = [i for i in range(n) if i + 1 not in failed]
    if len(working) != 1:
        raise InputError(f"a certificate needs exactly one working rotor; failed {list(failed)} leaves {len(working)}")
    j = working[0]
    eq = solve_equilibrium(veh, failed=failed, gyro_sign=gyro_sign)
    if not eq.exists or not eq.feasible:
        raise InputError(f"no feasible relaxed hover for failed motors {list(failed)} ({veh.name}, {gyro_sign})")
    omega_star = np.asarray(eq.omega_body, dtype=float)
    w_star = float(eq.rotor_speed[j])
    w_hover = float(np.sqrt(veh.mass * veh.gravity / (n * np.mean(veh.rotors.thrust_coefficient))))
    scale = np.concatenate([[np.linalg.norm(omega_star)] * 3, [w_hover] * n])
    scale[3 + j] = w_star
    torque = [0.0 if (i + 1 in failed and mode == "coast") else None for i in range(n)]
    attached = [0.0 if (i + 1 in failed and mode == "prop-loss") else None for i in range(n)]

    def scaled_rhs(u):
        def fn(y):
            x = y * ca.DM(scale)
            duty = ca.vertcat(*[u if i == j else 0.0 for i in range(n)])
            om_dot, w_dot, _ = rotational_dynamics(
                veh, x[:3], x[3:], duty, sigma=sigma, torque=torque, attached=attached
            )
            return ca.vertcat(om_dot, w_dot) / ca.DM(scale)

        return fn

    rng = np.random.default_rng(0)
    drift = _polynomial_of(scaled_rhs(0.0), 3 + n, rng, scale)
    at_one = _polynomial_of(scaled_rhs(1.0), 3 + n, rng, scale)
    inp = [a - b for a, b in zip(at_one, drift, strict=True)]
    return RateSystem(
        vehicle=veh,
        gyro_sign=gyro_sign,
        failure_mode=mode,
        failed=failed,
        working=j + 1,
        states=("p", "q", "r", *[f"w{i + 1}" for i in range(n)]),
        scale=scale,
        drift=drift,
        input=inp,
        omega_star=omega_star,
        w_star=w_star,
        u_star=float(eq.duty[j]),
        duty_min=float(veh.motor.duty_min),
        duty_max=float(veh.motor.duty_max),
    )


@dataclasses.dataclass(frozen=True)
class StartState:
    """The rates state at the failure and where it comes from.

    Attributes
    ----------
    x : (3 + n,) ndarray
        ``p, q, r`` (rad/s, FRD) and the rotor speeds (rad/s) at the instant of the failure.
    origin : str
        In words, e.g. ``"hover"`` or ``"passive closed loop, third failure 0.5 s after the double failure"``.
    """

    x: np.ndarray
    origin: str


def third_motor(system: RateSystem) -> int:
    """Return the failed motor farthest from the working rotor (1-based): the one that fails last after a delay.

    For a quadrotor that loses 2, 3 and 4 this is motor 3, opposite the working motor 1: the double failure
    of the opposing pair 2, 4 comes first, as in the paper's Fig. 7.
    """
    pos = system.vehicle.rotors.position
    j = system.working - 1
    return max(system.failed, key=lambda m: (float(np.linalg.norm(pos[m - 1, :2] - pos[j, :2])), -m))


def start_state(system: RateSystem, delay=None, x0=None, from_failed=None) -> StartState:
    """State at the failure of ``system.failed``.

    Parameters
    ----------
    system : RateSystem
        The rates subsystem: vehicle, failed motors, failure mode and gyro sign.
    delay : float, optional
        s: the passive INDI/WLS controller flies the failure of all failed motors but
        :func:`third_motor` (e.g. 2, 4 of 2, 3, 4) from hover at t = 1 s, in the same failure mode, and the
        third one fails ``delay`` s later; the state at that instant.
    x0 : array, optional
        A state: ``3 + n`` rates and rotor speeds, or a ``13 + n`` plant state (docs/model.md §M2).
    from_failed : tuple of int, optional
        Start in the relaxed hover of these failed motors (e.g. ``(2, 4)``), at the instant the remaining
        ones of ``system.failed`` fail.

    Returns
    -------
    StartState
        Rates (rad/s, FRD body axes) and rotor speeds (rad/s) at the failure. Default (none given): the
        healthy hover trim.
    """
    from relaxhover.equilibrium import solve_equilibrium
    from relaxhover.trim import hover_trim

    veh = system.vehicle
    n = veh.n_rotors
    given = [v is not None for v in (delay, x0, from_failed)]
    if sum(given) > 1:
        raise InputError("give at most one of a delay, a start state and a start relaxed hover")
    if x0 is not None:
        x = np.asarray(x0, dtype=float).ravel()
        if x.size == 13 + n:
            x = np.concatenate([x[3:6], x[13:]])
        if x.size != 3 + n or not np.all(np.isfinite(x)):
            raise InputError(f"start state: expected {3 + n} rates and rotor speeds or a {13 + n}-entry plant state")
        return StartState(x, "given state")
    if from_failed is not None:
        before = tuple(sorted(int(m) for m in from_failed))
        if not set(before) < set(system.failed):
            raise InputError(f"start relaxed hover: failed {list(before)} must be a subset of {list(system.failed)}")
        eq = solve_equilibrium(veh, failed=before, gyro_sign=system.gyro_sign)
        if not eq.exists:
            raise InputError(f"no relaxed hover with motors {list(before)} failed")
        x = np.concatenate([eq.omega_body, eq.rotor_speed])
        return StartState(x, f"relaxed hover with motors {','.join(map(str, before))} failed")
    if delay is None:
        trim = hover_trim(veh)
        return StartState(np.concatenate([np.zeros(3), trim.rotor_speed]), "hover")
    d = float(delay)
    if not math.isfinite(d) or d < 0:
        raise InputError(f"delay must be a finite number >= 0 s, got {delay!r}")
    if len(system.failed) < 2:
        raise InputError("a delayed failure needs at least two failed motors")
    from relaxhover.failures import MotorFailure
    from relaxhover.simulate import simulate

    t1 = 1.0
    last = third_motor(system)
    first = [m for m in system.failed if m != last]
    fails = [MotorFailure(m, t1, mode=system.failure_mode) for m in first]
    fails.append(MotorFailure(last, t1 + d, mode=system.failure_mode))
    res = simulate(veh, scenario="hover", failures=fails, duration=t1 + d + 0.01, gyro_sign=system.gyro_sign)
    k = int(np.argmin(np.abs(res.t - (t1 + d))))
    x = np.concatenate([res.omega_body[k], res.motor_speed[k]])
    origin = f"passive closed loop, motor {last} fails {d:g} s after motors {','.join(map(str, first))}"
    return StartState(x, origin)


@dataclasses.dataclass(frozen=True, eq=False)
class Domain:
    """A compact set ``D = {x in box : g_j(y) >= 0}`` that contains every trajectory (docs/certificate.md).

    Attributes
    ----------
    polynomials : list of Polynomial
        ``g_j`` in the scaled state.
    box : (n, 2) ndarray
        Bounding box, SI.
    notes : str
        Why it is forward invariant.
    """

    polynomials: list
    box: np.ndarray
    notes: str


def invariant_domain(system: RateSystem, start: StartState, margin: float = 0.05) -> Domain:
    """Build a domain that is forward invariant for every duty: the energy ellipsoid and the speed ranges.

    The gyroscopic terms do no work, so ``d/dt (Omega^T I Omega / 2) = Omega . M`` with ``M`` the thrust
    lever, yaw-reaction and damping moments: ``<= |Omega| M_max - Gamma_min |Omega|^2 < 0`` for
    ``|Omega| > M_max / Gamma_min``. The ellipsoid ``Omega^T I Omega <= lambda_max(I) Omega_lim^2`` with
    ``Omega_lim = (1 + margin) M_max / Gamma_min`` contains the start (it is enlarged if needed). The working
    rotor's speed stays in ``[0, (1 + margin) w_free]`` (``w_free``: its steady speed at ``duty_max``), a
    failed rotor's (duty 0) in ``[0, (1 + margin) w_i(0)]``.

    Parameters
    ----------
    system : RateSystem
        The rates subsystem: vehicle, working motor, scale and duty range.
    start : StartState
        The start: the ellipsoid contains its rates and the failed rotors' ranges its speeds (rad/s).
    margin : float, default 0.05
        Relative margin of the bounds (the invariance is then strict on the ellipsoid and the upper faces).

    Returns
    -------
    Domain
        The energy ellipsoid as a polynomial in ``y``, the bounding box (``p, q, r`` in rad/s, FRD body axes;
        rotor speeds in rad/s) and the notes.

    Raises
    ------
    InputError
        The vehicle has no positive rotational damping on some axis.
    """
    veh = system.vehicle
    n = veh.n_rotors
    j = system.working - 1
    m, r = veh.motor, veh.rotors
    kt, res, vb = m.torque_constant, m.resistance, m.battery_voltage
    # steady speed at duty_max: K_T w + R (d w^2 + b_f w) / K_T = u V
    qa = res * float(r.drag_coefficient[j]) / kt
    qb = kt + res * m.friction / kt
    w_free = (-qb + math.sqrt(qb * qb + 4 * qa * system.duty_max * vb)) / (2 * qa)
    w_top = np.empty(n)
    w_top[j] = (1 + margin) * w_free
    for i in range(n):
        if i != j:
            w_top[i] = (1 + margin) * max(float(start.x[3 + i]), 1e-3 * system.scale[3 + i])
    # bound of |M| (thrust lever arms in x-y, motor torques about z)
    lever = float(np.hypot(r.position[j, 0], r.position[j, 1]))
    m_xy = float(r.thrust_coefficient[j]) * w_top[j] ** 2 * lever
    m_z = max(kt * vb / res, kt * kt * w_top[j] / res) + float(r.drag_coefficient[j]) * w_top[j] ** 2
    for i in range(n):
        if i != j:
            m_z += (kt * kt / res + m.friction) * w_top[i] + float(r.drag_coefficient[i]) * w_top[i] ** 2
    gamma_min = float(np.min(veh.rotational_damping))
    if gamma_min <= 0:
        raise InputError("the invariant domain needs rotational damping > 0 on every axis")
    inertia = np.asarray(veh.inertia, dtype=float)
    lam = np.linalg.eigvalsh(inertia)
    om_lim = (1 + margin) * math.hypot(m_xy, m_z) / gamma_min
    energy2 = lam[-1] * om_lim**2  # 2 E_lim
    om0 = start.x[:3]
    energy2 = max(energy2, (1 + margin) * float(om0 @ inertia @ om0))
    # g_E(y) = 1 - (s y)^T I (s y) / (2 E_lim), rates scaled by scale[0:3]
    s = system.scale[:3]
    terms = {(0,) * system.n: 1.0}
    for a_ in range(3):
        for b_ in range(3):
            e = [0] * system.n
            e[a_] += 1
            e[b_] += 1
            terms[tuple(e)] = terms.get(tuple(e), 0.0) - inertia[a_, b_] * s[a_] * s[b_] / energy2
    g_energy = Polynomial(system.n, terms)
    ext = (1 + margin) * np.sqrt(energy2 * np.diag(np.linalg.inv(inertia)))
    box = np.zeros((system.n, 2))
    box[:3, 0], box[:3, 1] = -ext, ext
    box[3:, 1] = w_top
    notes = (
        f"rotational-energy ellipsoid Omega^T I Omega <= {energy2:.6g} J*2 (|Omega| <= Omega_lim = {om_lim:.4g} rad/s "
        f"on its boundary, where the energy decreases: M_max = {math.hypot(m_xy, m_z):.4g} N m, Gamma_min = "
        f"{gamma_min:.4g} N m s/rad); working rotor speed in [0, {w_top[j]:.6g}] rad/s (steady speed at duty_max "
        f"{w_free:.6g} rad/s); failed rotors (duty 0) below their start speeds"
    )
    return Domain([g_energy], box, notes)
