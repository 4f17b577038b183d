"""The simultaneous-failure optimal control problem: plant, terminal relaxed hover, objectives.

Problem (all SI, NED/FRD as in :mod:`relaxhover.plant`)::

    minimise    J(x, u)   (objective, below)  +  rho * sum_k |u_{k+1} - u_k|^2   (working rotors)
    subject to  x_dot = f(x, u)                 relaxhover plant, paper Eqs. 1-9, motor dynamics Eq. 7
                x(0)  = x0                      healthy hover trim, or any given state
                u_i(t) = 0                      failed rotors (duty 0 from t = 0; in their failure mode,
                                                docs/model.md §M11: brake -> back-EMF braking by Eq. 7,
                                                coast -> no motor torque, prop-loss -> only the bell spins)
                duty_min <= u_j(t) <= duty_max  working rotors
                |r(x(T))_i| <= tol_i            terminal relaxed hover (below)

Terminal relaxed hover, from :func:`relaxhover.equilibrium.solve_equilibrium` for the same failure
set, gyro sign and damping (``Omega_eq``, ``w_eq``, unit spin axis ``n_b`` with ``n_z < 0``)::

    Omega_b(T) - Omega_eq                  3 components, tol 1e-2 rad/s
    w_j(T) - w_eq,j                        working rotors, tol 0.1 rad/s
    M_bg(T)^T n_b - (-e_z)                 3 components, tol 1e-3 (the spin axis points up in NED;
                                           the yaw angle about it is free)
    e_z . M_bg(T)^T V_b(T)                 vertical velocity, tol 1e-3 m/s

Objectives (``z`` is NED down, so ``z_k - z_0`` is the altitude lost at grid point k):

* ``max-altitude-loss`` (default): epigraph ``z_k - z_0 <= s`` for k = 1..N, minimise ``s`` (m).
* ``altitude-integral``: ``(1/T) sum_k h (z_k - z_0)^2`` (m^2), mean squared altitude deviation.
* ``position-integral``: ``(1/T) sum_k h |s_k - s_0|^2`` (m^2), mean squared position deviation.

The regularisation weight ``rho`` (default 1e-4, objective units per unit duty squared) only
removes the non-uniqueness of the control where the altitude bound is inactive; its value at the
optimum is reported in meta.json. For
``max-altitude-loss`` a secondary term ``mu * (1/T) sum_k h (z_k - z_0)^2`` (``altitude_weight``
mu = 0.01 1/m) picks one trajectory out of the otherwise degenerate family after the lowest point
(without it the tail wanders, e.g. climbs metres above the start, and IPOPT stalls on the flat
directions); both terms are reported separately in meta.json.

Resolution rule: at least :data:`MIN_INTERVALS_PER_REV` = 8 control intervals per revolution at the
terminal spin rate ``|Omega_eq|`` over the whole horizon (and 2 RK4 sub-steps per interval by
default, i.e. >= 16 RK4 steps per revolution); fewer intervals raise :class:`InputError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from relaxhover.errors import InputError
from relaxhover.frames import dcm_from_quat
from relaxhover.plant import Plant
from relaxhover.vehicle import Vehicle

__all__ = [
    "OBJECTIVES",
    "MIN_INTERVALS_PER_REV",
    "TerminalTolerances",
    "TripleFailureProblem",
    "make_problem",
    "min_intervals",
    "state_scale",
]

OBJECTIVES = ("max-altitude-loss", "altitude-integral", "position-integral")
MIN_INTERVALS_PER_REV = 8


@dataclass(frozen=True)
class TerminalTolerances:
    """Accepted |residual| of the terminal relaxed-hover conditions (see module docstring)."""

    omega: float = 1e-2  # rad/s, each body-rate component
    rotor_speed: float = 0.1  # rad/s, each working rotor
    axis: float = 1e-3  # -, each NED component of the spin-axis error
    vertical_velocity: float = 1e-3  # m/s


# natural scales used by the soft (penalty) form of the terminal conditions
_PENALTY_SCALE = {"omega": 1.0, "rotor_speed": 10.0, "axis": 0.01, "vertical_velocity": 0.1}


def state_scale(n_rotors: int) -> np.ndarray:
    """Variable scaling: velocity 5 m/s, rates 50 rad/s, quaternion 1, position 5 m, rotors 1000 rad/s."""
    return np.concatenate([[5.0] * 3, [50.0] * 3, [1.0] * 4, [5.0] * 3, [1000.0] * n_rotors])


def min_intervals(horizon: float, spin_rate: float) -> int:
    """Fewest intervals meeting the resolution rule (>= 8 per revolution at ``spin_rate`` rad/s).

    Parameters
    ----------
    horizon : float
        Horizon T, s.
    spin_rate : float
        Terminal spin rate ``|Omega_eq|``, rad/s.

    Returns
    -------
    int
        ``ceil(MIN_INTERVALS_PER_REV * T * spin_rate / (2 pi))``.
    """
    return int(math.ceil(MIN_INTERVALS_PER_REV * horizon * spin_rate / (2 * math.pi) - 1e-9))


@dataclass(frozen=True, eq=False)
class TripleFailureProblem:
    """A validated failure OCP (built by :func:`make_problem`).

    Attributes
    ----------
    plant : Plant
    failed : tuple of int
        1-based motor numbers that fail at t = 0.
    working : tuple of int
        0-based indices of the remaining rotors.
    horizon : float
        s.
    intervals, substeps : int
    objective : str
    x0 : (13+n,) ndarray
        Initial plant state.
    equilibrium : relaxhover.equilibrium.Equilibrium
        Terminal relaxed hover.
    regularization : float
    tolerances : TerminalTolerances
    failure_mode : str
        What the failed rotors do from t = 0 (``brake``, ``coast`` or ``prop-loss``, docs/model.md §M11).
    """

    plant: Plant
    failed: tuple
    working: tuple
    horizon: float
    intervals: int
    substeps: int
    objective: str
    x0: np.ndarray
    equilibrium: object
    regularization: float = 1e-4
    tolerances: TerminalTolerances = field(default_factory=TerminalTolerances)
    altitude_weight: float = 0.0
    failure_mode: str = "brake"

    @property
    def vehicle(self) -> Vehicle:
        """Vehicle of the plant."""
        return self.plant.vehicle

    @property
    def h(self) -> float:
        """Interval length (horizon / intervals), s."""
        return self.horizon / self.intervals

    def full_duty(self, u_working):
        """Symbolic duty of all rotors from the working rotors' (failed rotors at 0)."""
        u = ca.SX.zeros(self.vehicle.n_rotors) if isinstance(u_working, ca.SX) else ca.MX.zeros(self.vehicle.n_rotors)
        for i, j in enumerate(self.working):
            u[j] = u_working[i]
        return u

    @property
    def n_terminal(self) -> int:
        """Length of the terminal residual: body rates (3), working rotor speeds, spin-axis error (3), vz."""
        return 3 + len(self.working) + 3 + 1

    def terminal_residual(self, x, scaled=True):
        """Terminal residual ``r(x)`` (SX/MX/DM); divided by the tolerances if ``scaled``.

        Order: body rates (3), working rotor speeds, NED spin-axis error (3), vertical velocity.

        Parameters
        ----------
        x : (13+n,) casadi.SX, casadi.MX or casadi.DM
            Plant state (:class:`relaxhover.plant.StateLayout` order, SI; FRD body rates and velocity).
        scaled : bool
            Divide each residual by its tolerance (:meth:`tolerance_vector`).

        Returns
        -------
        (n_terminal, 1) casadi.SX, casadi.MX or casadi.DM
            Body-rate error (rad/s, FRD), working rotor speed errors (rad/s), spin-axis error (NED,
            unitless), NED vertical velocity (m/s, down positive); in tolerance units if ``scaled``.
        """
        lay = self.plant.layout
        eq = self.equilibrium
        om = x[lay.omega_body]
        w = x[lay.rotor_speed]
        m_bg = dcm_from_quat(x[lay.quaternion_bg])
        axis = ca.mtimes(m_bg.T, ca.DM(eq.thrust_axis_body)) + ca.DM([0, 0, 1.0])
        vz = ca.mtimes(m_bg.T, x[lay.velocity_body])[2]
        w_err = ca.vertcat(*[w[j] - float(eq.rotor_speed[j]) for j in self.working])
        r = ca.vertcat(om - ca.DM(eq.omega_body), w_err, axis, vz)
        if scaled:
            r = r / ca.DM(self.tolerance_vector())
        return r

    def tolerance_vector(self) -> np.ndarray:
        """Return the accepted |residual| per terminal condition, in the order of :meth:`terminal_residual`.

        Body rates in rad/s, working rotor speeds in rad/s, NED spin-axis error (unitless), vertical velocity
        in m/s.
        """
        t = self.tolerances
        return np.array([t.omega] * 3 + [t.rotor_speed] * len(self.working) + [t.axis] * 3 + [t.vertical_velocity])

    def penalty_scale(self) -> np.ndarray:
        """Return the natural scale per terminal condition of the soft (penalty) form.

        Same order and units as :meth:`tolerance_vector`.
        """
        s = _PENALTY_SCALE
        return np.array(
            [s["omega"]] * 3 + [s["rotor_speed"]] * len(self.working) + [s["axis"]] * 3 + [s["vertical_velocity"]]
        )

    def terminal_residual_np(self, x) -> np.ndarray:
        """Unscaled terminal residual of a numeric state (NumPy)."""
        return np.array(self.terminal_residual(ca.DM(np.asarray(x, float)), scaled=False)).ravel()


def make_problem(
    vehicle: Vehicle,
    failed=(2, 3, 4),
    horizon: float = 6.0,
    intervals: int | None = None,
    substeps: int = 2,
    objective: str = "max-altitude-loss",
    gyro_sign: str = "physical",
    damping=None,
    x0=None,
    regularization: float = 1e-4,
    tolerances: TerminalTolerances | None = None,
    intervals_per_rev: float = 10.0,
    altitude_weight: float = 0.01,
    failure_mode: str = "brake",
) -> TripleFailureProblem:
    """Validate the inputs and assemble a :class:`TripleFailureProblem`.

    ``intervals=None`` picks ``ceil(intervals_per_rev * T * |Omega_eq| / 2 pi)``.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle (:class:`relaxhover.vehicle.Vehicle`).
    failed : iterable of int
        1-based motor numbers that fail at t = 0 (distinct; at least one, and at least one rotor left).
    horizon : float
        Fixed horizon T, s (> 0).
    intervals : int, optional
        Control intervals N (at least :func:`min_intervals`); default from ``intervals_per_rev``, never
        fewer than the resolution rule allows.
    substeps : int
        RK4 sub-steps per control interval (>= 1).
    objective : str
        One of :data:`OBJECTIVES` (module docstring).
    gyro_sign : {"physical", "paper"}
        Sign of the rotor gyroscopic moment (docs/model.md §M4), of the plant and of the relaxed hover.
    damping : float or 3 floats, optional
        Rotational damping override of the vehicle, N m s/rad (:class:`relaxhover.plant.Plant`).
    x0 : (13+n,) array_like, optional
        Initial plant state (:class:`relaxhover.plant.StateLayout` order, SI; unit quaternion); default: the
        healthy hover trim.
    regularization : float
        Weight rho of the control-rate regularisation (>= 0; objective units per unit duty squared).
    tolerances : TerminalTolerances, optional
        Terminal tolerances (default :class:`TerminalTolerances`).
    intervals_per_rev : float
        Intervals per revolution at the terminal spin rate when ``intervals`` is None.
    altitude_weight : float
        Weight mu of the secondary altitude term, 1/m (>= 0); used with ``max-altitude-loss`` only (else 0).
    failure_mode : {"brake", "coast", "prop-loss"}
        What the failed rotors do from t = 0 (docs/model.md §M11).

    Returns
    -------
    TripleFailureProblem
        The validated problem, with its terminal relaxed hover.

    Raises
    ------
    InputError
        No remaining rotor, unknown motor, horizon <= 0, too few intervals for the
        resolution rule, unknown objective, bad initial state, or no relaxed hover exists.
    """
    from relaxhover.equilibrium import solve_equilibrium
    from relaxhover.failures import parse_failure_mode
    from relaxhover.trim import hover_trim

    n = vehicle.n_rotors
    failed = tuple(sorted(int(m) for m in failed))
    if any(not 1 <= m <= n for m in failed) or len(set(failed)) != len(failed):
        raise InputError(f"failed motors {list(failed)} invalid for a vehicle with motors 1..{n}")
    working = tuple(i for i in range(n) if i + 1 not in failed)
    if not working:
        raise InputError("no remaining rotor: at least one motor must keep working")
    if not failed:
        raise InputError("no failed motor: give at least one motor to --failed")
    if not (isinstance(horizon, int | float) and math.isfinite(horizon) and horizon > 0):
        raise InputError(f"horizon must be a positive number of seconds, got {horizon}")
    if objective not in OBJECTIVES:
        raise InputError(f"objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}")
    if substeps < 1:
        raise InputError(f"substeps must be >= 1, got {substeps}")
    if not altitude_weight >= 0:
        raise InputError(f"altitude_weight must be >= 0, got {altitude_weight}")
    if not regularization >= 0:
        raise InputError(f"regularization must be >= 0, got {regularization}")
    failure_mode = parse_failure_mode(failure_mode)
    plant = Plant(vehicle, gyro_sign=gyro_sign, damping=damping, failed_modes=dict.fromkeys(failed, failure_mode))
    eq = solve_equilibrium(plant.vehicle, failed=failed, gyro_sign=gyro_sign)
    if not eq.exists or not eq.feasible:
        raise InputError(f"no feasible relaxed hover for failed motors {list(failed)} ({vehicle.name}, {gyro_sign})")
    need = min_intervals(horizon, eq.spin_rate)
    if intervals is None:
        intervals = max(need, int(math.ceil(intervals_per_rev * horizon * eq.spin_rate / (2 * math.pi))))
    if int(intervals) != intervals or intervals < max(need, 1):
        raise InputError(
            f"{intervals} intervals cannot resolve the spin: the terminal spin rate {eq.spin_rate:.1f} rad/s over "
            f"{horizon:g} s needs >= {need} ({MIN_INTERVALS_PER_REV} per revolution)"
        )
    if x0 is None:
        x0 = hover_trim(plant.vehicle).state
    x0 = np.asarray(x0, dtype=float).ravel()
    if x0.shape != (plant.nx,) or not np.all(np.isfinite(x0)):
        raise InputError(f"initial state must be {plant.nx} finite numbers")
    if not abs(np.linalg.norm(x0[plant.layout.quaternion_bg]) - 1) < 1e-6:
        raise InputError("initial state: the quaternion must have unit norm")
    return TripleFailureProblem(
        plant=plant,
        failed=failed,
        working=working,
        horizon=float(horizon),
        intervals=int(intervals),
        substeps=int(substeps),
        objective=objective,
        x0=x0,
        equilibrium=eq,
        regularization=float(regularization),
        tolerances=tolerances or TerminalTolerances(),
        altitude_weight=float(altitude_weight) if objective == "max-altitude-loss" else 0.0,
        failure_mode=failure_mode,
    )
