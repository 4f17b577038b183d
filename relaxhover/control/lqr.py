"""Failure-aware relaxed-hover LQR: the primary-axis controller of Mueller & D'Andrea (ICRA 2014).

The controller holds a multirotor with failed rotors in the relaxed hover of its failure set
(:mod:`relaxhover.equilibrium`): the body spins at ``Omega_0 = lambda n_0`` about the body axis ``n_0``
(FRD, unit, up) that stays vertical, the working rotors turn at constant speeds ``w_0`` with duty ``u_0``.

Design model
------------
The relaxed hover is periodic in NED but an equilibrium of the body-frame dynamics
(:func:`relaxhover.linearize.linearize`, tangent chart), so the design is time invariant. The LQR state is
(FRD body axes, SI units)::

    dx = [p - p0, q - q0, r - r0,  e_1, e_2,  w_j - w0_j (working rotors j),  v_down,  z - z_ref]

* ``e = T^T (n_des,b - n_0)``: the reduced-attitude error, ``n_des,b = M_bg n_des`` the desired world
  up-vector (NED ``[0, 0, -1]`` without a horizontal command) in body axes, ``T`` the tangent basis at ``n_0``
  (:func:`relaxhover.linearize.tangent_basis`). For ``n_des`` vertical, ``n_des,b = n_b`` and ``e`` is to
  first order the chart coordinate ``xi`` of the linearisation (``d xi = T^T d n`` at ``n_0``); it is bounded
  (``|e| <= 2``) and defined for every attitude, so the law is global;
* rotor speeds follow the DC-motor law (paper Eq. 7); failed rotors are neither states nor inputs
  (back-EMF braking, uncontrollable and stable);
* ``v_down`` (m/s) the NED vertical velocity and ``z`` (m, NED down) the altitude: the linear model is the
  linearisation extended by ``z_dot = v_down``.

Inputs are the duty deviations ``du_j = u_j - u0_j`` of the working rotors. With Bryson's rule
(:class:`LqrWeights`) ``Q = diag(1/dx_max^2)``, ``R = diag(1/du_max^2)`` and ``K`` from the continuous
algebraic Riccati equation, the law is::

    u_j = clip(u0_j - K_j dx_sat, duty_min, duty_max)  (working rotors),   u_i = 0  (failed rotors)

where ``dx_sat`` is ``dx`` with the tilt error limited in norm and the yaw-rate error in magnitude
(:class:`ErrorLimits`): far from the relaxed hover the law's demand stays within what the rotors can give.
The controller is checked stable in continuous time and as the zero-order-hold loop at its sample time
(:attr:`LqrDesign.stable`).

Horizontal position (outer loop)
--------------------------------
As in Mueller & D'Andrea, the horizontal acceleration is the average thrust along the tilted primary axis.
A PD loop on the NED position and velocity of the centre of the CG's circle,
``s_c = s - M_bg^T r_0``, ``v_c = M_bg^T (V_b - V_b0)`` (``V_b0`` the body velocity of the relaxed hover,
``r_0 = -(n_0 x V_b0)/lambda`` the CG's offset from the circle centre, body axes; both are constant on
the relaxed hover), commands the horizontal acceleration
``a_h = sat(-k_p (s_c - s_ref) - k_d v_c, g tan(tilt_max))`` and with it the desired world up-vector
``n_des = (a_n, a_e, -g)/|.|`` (NED), ``n_des,b = M_bg n_des``. On the relaxed hover at the reference
``a_h = 0``, ``n_des,b = n_b = n_0`` and ``dx = 0``: the law drives the body-fixed primary axis ``n_0``
to the desired world direction.

Measurements are the true plant states (rates, attitude, velocity, position and rotor speeds); the
controller knows the failure set (failure-aware, unlike :class:`relaxhover.control.PassiveController`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import casadi as ca
import numpy as np

from ..errors import InputError
from ..frames import dcm_from_quat
from ..io import load_npz, save_npz
from ..plant import StateLayout, gyro_factor
from ..vehicle import Vehicle, load_vehicle

__all__ = ["LqrWeights", "ErrorLimits", "OuterLoop", "LqrDesign", "design_lqr", "LqrController"]

#: Controller sample time of the discrete (zero-order-hold) controller, s (400 Hz, as the passive one).
DEFAULT_TS = 0.0025


@dataclass(frozen=True)
class LqrWeights:
    """Bryson's-rule weights: the largest acceptable deviation of each state and input.

    ``Q = diag(1/dx_max^2)``, ``R = diag(1/du_max^2)``.

    Attributes
    ----------
    roll_pitch_rate : float
        ``p, q`` deviation, rad/s.
    yaw_rate : float
        ``r`` deviation, rad/s.
    tilt : float
        Reduced-attitude error ``e`` (about rad for small errors).
    rotor_speed : float
        Working-rotor speed deviation, rad/s.
    vertical_speed : float
        NED vertical speed, m/s.
    altitude : float
        Altitude error, m.
    duty : float or None
        Duty deviation; None: half the smallest margin of the trim duty to the duty limits
        (at least 0.05), so that the linear law uses the admissible range without living on it.
    """

    roll_pitch_rate: float = 5.0
    yaw_rate: float = 10.0
    tilt: float = 0.1
    rotor_speed: float = 300.0
    vertical_speed: float = 1.0
    altitude: float = 1.0
    duty: float | None = None

    def __post_init__(self):
        """Validate the fields (InputError)."""
        for k, v in asdict(self).items():
            if v is None and k == "duty":
                continue
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise InputError(f"LQR weight {k} must be a positive number, got {v!r}")


@dataclass(frozen=True)
class ErrorLimits:
    """Saturation of the errors fed to the linear law (large-error behaviour).

    Far from the relaxed hover (e.g. just after a further rotor failure) the unsaturated linear law asks
    the working rotors for large duty swings that end in a flat spin about a transverse axis. Limiting the
    reduced-attitude error and the yaw-rate error keeps the law's demand within what the rotors can give;
    near the relaxed hover (errors below the limits) the law is the linear LQR.

    Attributes
    ----------
    tilt : float
        Largest norm of the reduced-attitude error ``e`` used by the law (about rad).
    yaw_rate : float
        Largest magnitude of the yaw-rate error ``r - r0`` used by the law, rad/s.
    """

    tilt: float = 0.15
    yaw_rate: float = 15.0

    def __post_init__(self):
        """Validate the fields (InputError)."""
        for k, v in asdict(self).items():
            if not (isinstance(v, int | float) and v > 0):
                raise InputError(f"LQR error limit {k} must be a positive number (inf: no limit), got {v!r}")


@dataclass(frozen=True)
class OuterLoop:
    """Horizontal position loop (module docstring).

    Attributes
    ----------
    kp : float
        Position gain, 1/s^2.
    kd : float
        Velocity gain, 1/s.
    tilt_max : float
        Largest commanded tilt of the primary axis from the vertical, rad.
    """

    kp: float = 0.5
    kd: float = 1.0
    tilt_max: float = 0.2

    def __post_init__(self):
        """Validate the fields (InputError)."""
        for k, v in asdict(self).items():
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise InputError(f"outer-loop parameter {k} must be a non-negative number, got {v!r}")
        if not self.tilt_max < math.pi / 2:
            raise InputError(f"outer-loop tilt_max must be below pi/2 rad, got {self.tilt_max!r}")


@dataclass(frozen=True, eq=False)
class LqrDesign:
    """The linear design about one relaxed hover.

    Attributes
    ----------
    A, B : ndarray
        Design model ``dx_dot = A dx + B du`` (state order in ``state_names``), SI units.
    Q, R : ndarray
        Bryson weights.
    K : ndarray
        State-feedback gain, ``du = -K dx``.
    state_names, input_names : list of str
    closed_loop_eigenvalues : ndarray
        Of ``A - B K``, 1/s, sorted by real part.
    open_loop_eigenvalues : ndarray
        Of ``A``.
    discrete_eigenvalues : ndarray
        Of the zero-order-hold closed loop at the sample time ``ts`` (``Phi - Gamma K``).
    ts : float
        Sample time of the discrete check, s.
    uncontrollable : ndarray
        Eigenvalues failing the PBH test (empty for a valid design).
    omega0, n0, w0, u0, velocity_body0 : ndarray
        Relaxed hover: body rates (rad/s), up axis (FRD), rotor speeds (rad/s, all rotors), duty of the
        working rotors, body velocity (m/s).
    failed : tuple of int
        1-based failed rotors.
    gyro_sign : str
    damping : ndarray
        Gamma, N m s/rad.
    vehicle : str
    """

    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    K: np.ndarray
    state_names: list
    input_names: list
    closed_loop_eigenvalues: np.ndarray
    open_loop_eigenvalues: np.ndarray
    discrete_eigenvalues: np.ndarray
    ts: float
    uncontrollable: np.ndarray
    omega0: np.ndarray
    n0: np.ndarray
    w0: np.ndarray
    u0: np.ndarray
    velocity_body0: np.ndarray
    failed: tuple
    gyro_sign: str
    damping: np.ndarray
    vehicle: str = ""

    @property
    def stable(self) -> bool:
        """All continuous closed-loop eigenvalues in the open left half plane and the ZOH loop inside |z| < 1."""
        return bool(np.all(self.closed_loop_eigenvalues.real < 0) and np.all(np.abs(self.discrete_eigenvalues) < 1))

    _ARRAYS = (
        "A",
        "B",
        "Q",
        "R",
        "K",
        "closed_loop_eigenvalues",
        "open_loop_eigenvalues",
        "discrete_eigenvalues",
        "uncontrollable",
        "omega0",
        "n0",
        "w0",
        "u0",
        "velocity_body0",
        "damping",
    )

    def to_npz(self, path) -> None:
        """Write the design (arrays + meta.json) atomically."""
        arrays = {k: np.asarray(getattr(self, k)) for k in self._ARRAYS}
        meta = {
            "state_names": self.state_names,
            "input_names": self.input_names,
            "ts": self.ts,
            "failed": list(self.failed),
            "gyro_sign": self.gyro_sign,
            "vehicle": self.vehicle,
            "kind": "relaxhover.lqr_design",
        }
        save_npz(path, arrays, meta)

    @classmethod
    def from_npz(cls, path) -> LqrDesign:
        """Read a file written by :meth:`to_npz`."""
        arr, meta = load_npz(path)
        return cls(
            **{k: np.asarray(arr[k]) for k in cls._ARRAYS},
            state_names=list(meta["state_names"]),
            input_names=list(meta["input_names"]),
            ts=float(meta["ts"]),
            failed=tuple(meta["failed"]),
            gyro_sign=meta["gyro_sign"],
            vehicle=meta.get("vehicle", ""),
        )


def _sorted(ev):
    ev = np.asarray(ev, dtype=complex)
    return ev[np.lexsort((ev.imag, ev.real))]


def design_lqr(
    vehicle: Vehicle,
    equilibrium,
    weights: LqrWeights | None = None,
    ts: float = DEFAULT_TS,
    gyro_sign: str | None = None,
    damping=None,
) -> LqrDesign:
    """LQR gain about a relaxed hover (module docstring).

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle of the equilibrium.
    equilibrium : Equilibrium
        The target relaxed hover (``exists`` and ``feasible``).
    weights : LqrWeights, optional
        Bryson's-rule weights (default ``LqrWeights()``).
    ts : float
        Sample time for the zero-order-hold stability check, s.
    gyro_sign : {"physical", "paper"}, optional
        Gyroscopic sign of the design model; default the equilibrium's (see
        :func:`relaxhover.linearize.linearize`).
    damping : float or 3 floats, optional
        Rotational damping Gamma of the design model, N m s/rad (body FRD axes); default the equilibrium's.

    Returns
    -------
    LqrDesign
        Design model, weights, gain and eigenvalue checks.

    Raises
    ------
    InputError
        No feasible equilibrium, or the design model is not controllable (PBH).
    """
    # python-control (via relaxhover.linearize) and scipy.linalg load on first use, not on import of the package
    import control
    import scipy.linalg

    from ..linearize import linearize, pbh_uncontrollable

    weights = LqrWeights() if weights is None else weights
    if not getattr(equilibrium, "exists", True):
        raise InputError("no relaxed hover to design the LQR about: " + getattr(equilibrium, "reason", ""))
    if not getattr(equilibrium, "feasible", True):
        raise InputError("the relaxed hover is not feasible: " + getattr(equilibrium, "reason", ""))
    lin = linearize(vehicle, equilibrium, gyro_sign=gyro_sign, damping=damping, chart="tangent")
    n = vehicle.n_rotors
    failed = lin.failed
    work = [i for i in range(n) if i + 1 not in set(failed)]
    keep = [0, 1, 2, 3, 4, *[5 + i for i in work], 5 + n]
    nx = len(keep) + 1
    a = np.zeros((nx, nx))
    a[:-1, :-1] = lin.A[np.ix_(keep, keep)]
    a[-1, -2] = 1.0  # z_dot = v_down
    b = np.zeros((nx, len(work)))
    b[:-1] = lin.B[keep]
    names = ["p", "q", "r", "e1", "e2", *[f"w_rotor{i + 1}" for i in work], "v_down", "z"]
    u0 = lin.u0
    mot = vehicle.motor
    du_max = weights.duty
    if du_max is None:
        du_max = max(0.05, 0.5 * float(np.min(np.minimum(u0 - mot.duty_min, mot.duty_max - u0))))
    xmax = [weights.roll_pitch_rate] * 2 + [weights.yaw_rate] + [weights.tilt] * 2
    xmax += [weights.rotor_speed] * len(work) + [weights.vertical_speed, weights.altitude]
    q = np.diag(1.0 / np.asarray(xmax) ** 2)
    r = np.eye(len(work)) / du_max**2
    om0 = np.asarray(equilibrium.omega_body, dtype=float)
    w0 = np.asarray(equilibrium.rotor_speed, dtype=float)
    scale = [1 / max(1.0, np.linalg.norm(om0))] * 3 + [1.0, 1.0] + [1 / max(1.0, float(np.max(w0)))] * len(work)
    sys = control.ss(a, b, np.eye(nx), 0.0)
    unc = pbh_uncontrollable(sys, [*scale, 1.0, 1.0])
    if unc.size:
        raise InputError(
            f"LQR design model of failure set {failed} is not controllable (PBH): modes {np.round(unc, 4).tolist()}"
        )
    p = scipy.linalg.solve_continuous_are(a, b, q, r)
    k = np.linalg.solve(r, b.T @ p)
    acl = a - b @ k
    # zero-order hold at ts (exact matrix exponential of the augmented system)
    m = np.zeros((nx + b.shape[1],) * 2)
    m[:nx, :nx], m[:nx, nx:] = a * ts, b * ts
    e = scipy.linalg.expm(m)
    phi, gam = e[:nx, :nx], e[:nx, nx:]
    damping_used = np.asarray(getattr(equilibrium, "damping", vehicle.rotational_damping), dtype=float)
    if damping is not None:
        damping_used = np.broadcast_to(np.asarray(damping, dtype=float), (3,)).copy()
    return LqrDesign(
        A=a,
        B=b,
        Q=q,
        R=r,
        K=k,
        state_names=names,
        input_names=list(lin.input_names),
        closed_loop_eigenvalues=_sorted(np.linalg.eigvals(acl)),
        open_loop_eigenvalues=_sorted(np.linalg.eigvals(a)),
        discrete_eigenvalues=_sorted(np.linalg.eigvals(phi - gam @ k)),
        ts=float(ts),
        uncontrollable=unc,
        omega0=om0,
        n0=np.asarray(equilibrium.thrust_axis_body, dtype=float),
        w0=w0,
        u0=np.asarray(u0, float),
        velocity_body0=np.asarray(equilibrium.velocity_body, dtype=float),
        failed=tuple(failed),
        gyro_sign=lin.gyro_sign,
        damping=damping_used,
        vehicle=vehicle.name,
    )


class LqrController:
    """Failure-aware relaxed-hover LQR with the :class:`relaxhover.control.PassiveController` interface.

    Parameters
    ----------
    vehicle : Vehicle or str
        Vehicle (bundled name, file or object).
    failed : iterable of int
        1-based failed rotors: the failure set whose relaxed hover is the target (the final failure set
        of a scenario).
    gyro_sign : {"physical", "paper"}
        Gyroscopic sign of the design model (must match the simulated plant).
    damping : float or 3 floats, optional
        Rotational damping Gamma, N m s/rad (default the vehicle file's).
    weights : LqrWeights, optional
        Bryson's-rule weights of the design (default ``LqrWeights()``).
    outer : OuterLoop, optional
        Horizontal position loop (default ``OuterLoop()``).
    limits : ErrorLimits, optional
        Saturation of the errors fed to the law (default ``ErrorLimits()``).
    ts : float
        Sample time of the discrete controller, s (default 0.0025, 400 Hz).
    objective : str
        Relaxed-hover family member (``solve_equilibrium`` objective) when the system is not square.
    position_ref : 3 floats
        NED position (m) that :attr:`law` holds (the circle centre and the altitude).

    Attributes
    ----------
    Ts : float
        Sample time, s.
    nxc : int
        Controller state size (3: the held NED reference position, m).
    step : casadi.Function
        ``lqr_step(xc[3], x_plant[13+n], sticks[4]) -> (u_cmd[n], xc_next[3], diag)``: the law at the
        sample instant (zero-order hold); sticks are ignored; the reference is held.
    law : casadi.Function
        ``lqr_law(x[13+n]) -> u[n]``: continuous-time state feedback holding ``position_ref``.
    law_with_reference : casadi.Function
        ``lqr_law_ref(x[13+n], s_ref[3]) -> u[n]``.
    diag_names : list of str
        ``e1, e2`` (reduced-attitude error), ``dp, dq, dr`` (rad/s), ``dz`` (m, down positive),
        ``v_down`` (m/s), ``tilt_cmd`` (commanded primary-axis tilt, rad), ``n_saturated`` (working rotors
        at a duty limit).
    design : LqrDesign
    equilibrium : Equilibrium
        The target relaxed hover.
    u_trim : (n,) ndarray
        Duty of the relaxed hover (failed rotors 0).
    x_target : (13+n,) ndarray
        Plant state on the relaxed hover at the NED origin (:meth:`Equilibrium.plant_state`).
    """

    def __init__(
        self,
        vehicle: Vehicle | str = "minnie",
        failed=(2, 3, 4),
        gyro_sign: str = "physical",
        damping=None,
        weights: LqrWeights | None = None,
        outer: OuterLoop | None = None,
        limits: ErrorLimits | None = None,
        ts: float = DEFAULT_TS,
        objective: str = "min-power",
        position_ref=(0.0, 0.0, 0.0),
    ):
        from ..equilibrium import solve_equilibrium

        gyro_factor(gyro_sign)
        veh = load_vehicle(vehicle)
        if damping is not None:
            veh = veh.with_damping(damping)
        if not (isinstance(ts, int | float) and math.isfinite(ts) and ts > 0):
            raise InputError(f"LQR sample time must be a positive number of seconds, got {ts!r}")
        self.vehicle = veh
        self.n = veh.n_rotors
        failed = tuple(sorted(int(f) for f in failed))
        eq = solve_equilibrium(veh, failed=failed, gyro_sign=gyro_sign, objective=objective)
        if not eq.exists:
            raise InputError(f"LQR controller: no relaxed hover for failed motors {list(failed)}: {eq.reason}")
        if not eq.feasible:
            raise InputError(f"LQR controller: relaxed hover of failed motors {list(failed)} infeasible: {eq.reason}")
        self.equilibrium = eq
        self.failed = failed
        self.gyro_sign = gyro_sign
        self.weights = LqrWeights() if weights is None else weights
        self.outer = OuterLoop() if outer is None else outer
        self.limits = ErrorLimits() if limits is None else limits
        self.Ts = float(ts)
        self.design = design_lqr(veh, eq, self.weights, ts=self.Ts, gyro_sign=gyro_sign)
        self.work = [i for i in range(self.n) if i + 1 not in set(failed)]
        self.u_trim = np.asarray(eq.duty, dtype=float).copy()
        self.u_trim[[i for i in range(self.n) if i not in self.work]] = 0.0
        self.x_target = eq.plant_state()
        self.plant_layout = StateLayout(self.n)
        self.nxc = 3
        ref = np.asarray(position_ref, dtype=float).reshape(-1)
        if ref.shape != (3,) or not np.all(np.isfinite(ref)):
            raise InputError(f"position_ref must be 3 finite numbers (NED, m), got {position_ref!r}")
        self.position_ref = ref
        self.law_with_reference, self._dx_fn = self._build_law()
        xs = ca.SX.sym("x", self.plant_layout.nx)
        self.law = ca.Function("lqr_law", [xs], [self.law_with_reference(xs, ca.DM(ref))], ["x"], ["u"])
        self.step, self.diag_names = self._build_step()
        self._init_fn = self._build_init()

    # ------------------------------------------------------------------ law
    def _errors(self, x, s_ref):
        """LQR state deviation dx (SX) and the commanded tilt for plant state x and reference s_ref."""
        from ..linearize import tangent_basis

        d, lay, veh = self.design, self.plant_layout, self.vehicle
        v_b, om, q, s, w = (
            x[lay.velocity_body],
            x[lay.omega_body],
            x[lay.quaternion_bg],
            x[lay.position_ned],
            x[lay.rotor_speed],
        )
        m_bg = dcm_from_quat(q)
        lam = float(np.linalg.norm(d.omega0)) * float(np.sign(d.omega0 @ d.n0) or 1.0)
        r0 = -np.cross(d.n0, d.velocity_body0) / lam if abs(lam) > 1e-9 else np.zeros(3)
        s_c = s - ca.mtimes(m_bg.T, ca.DM(r0))
        v_c = ca.mtimes(m_bg.T, v_b - ca.DM(d.velocity_body0))
        o = self.outer
        a_h = -o.kp * (s_c[0:2] - s_ref[0:2]) - o.kd * v_c[0:2]
        a_max = veh.gravity * math.tan(o.tilt_max)
        a_h = a_h * a_max / ca.fmax(ca.norm_2(a_h), a_max)
        n_des = ca.vertcat(a_h, -veh.gravity)
        n_des = n_des / ca.norm_2(n_des)
        n_des_b = ca.mtimes(m_bg, n_des)
        tb = ca.DM(tangent_basis(d.n0))
        e = ca.mtimes(tb.T, n_des_b - ca.DM(d.n0))
        v_down = ca.mtimes(m_bg.T, v_b)[2]
        dx = ca.vertcat(om - ca.DM(d.omega0), e, w[self.work] - ca.DM(d.w0[self.work]), v_down, s[2] - s_ref[2])
        tilt_cmd = ca.atan2(ca.norm_2(a_h), veh.gravity)
        return dx, tilt_cmd

    def _build_law(self):
        mot = self.vehicle.motor
        x = ca.SX.sym("x", self.plant_layout.nx)
        s_ref = ca.SX.sym("s_ref", 3)
        dx, tilt_cmd = self._errors(x, s_ref)
        lim = self.limits
        e = dx[3:5]
        e = e * lim.tilt / ca.fmax(ca.norm_2(e), lim.tilt) if math.isfinite(lim.tilt) else e
        dr = ca.fmin(ca.fmax(dx[2], -lim.yaw_rate), lim.yaw_rate)
        dx_sat = ca.vertcat(dx[0:2], dr, e, dx[5:])
        u_lin = ca.DM(self.design.u0) - ca.mtimes(ca.DM(self.design.K), dx_sat)
        u_w = ca.fmin(ca.fmax(u_lin, mot.duty_min), mot.duty_max)
        u_all = [ca.SX(0.0)] * self.n
        for a, i in enumerate(self.work):
            u_all[i] = u_w[a]
        u = ca.vertcat(*u_all)
        n_sat = ca.sum1(ca.if_else(u_lin != u_w, 1.0, 0.0))
        law = ca.Function("lqr_law_ref", [x, s_ref], [u], ["x", "s_ref"], ["u"])
        dx_fn = ca.Function("lqr_dx", [x, s_ref], [dx, tilt_cmd, n_sat], ["x", "s_ref"], ["dx", "tilt_cmd", "n_sat"])
        return law, dx_fn

    def _build_step(self):
        xc = ca.SX.sym("xc", self.nxc)
        x = ca.SX.sym("x_plant", self.plant_layout.nx)
        sticks = ca.SX.sym("sticks", 4)
        u = self.law_with_reference(x, xc)
        dx, tilt_cmd, n_sat = self._dx_fn(x, xc)
        nw = len(self.work)
        diag = {
            "e1": dx[3],
            "e2": dx[4],
            "dp": dx[0],
            "dq": dx[1],
            "dr": dx[2],
            "dz": dx[6 + nw],
            "v_down": dx[5 + nw],
            "tilt_cmd": tilt_cmd,
            "n_saturated": n_sat,
        }
        names = list(diag)
        fn = ca.Function(
            "lqr_step",
            [xc, x, sticks],
            [u, xc, ca.vertcat(*diag.values())],
            ["xc", "x_plant", "sticks"],
            ["u_cmd", "xc_next", "diag"],
        )
        return fn, names

    def _build_init(self):
        d = self.design
        x = ca.SX.sym("x_plant", self.plant_layout.nx)
        lay = self.plant_layout
        m_bg = dcm_from_quat(x[lay.quaternion_bg])
        lam = float(np.linalg.norm(d.omega0)) * float(np.sign(d.omega0 @ d.n0) or 1.0)
        r0 = -np.cross(d.n0, d.velocity_body0) / lam if abs(lam) > 1e-9 else np.zeros(3)
        s_c = x[lay.position_ned] - ca.mtimes(m_bg.T, ca.DM(r0))
        return ca.Function("lqr_init", [x], [s_c], ["x_plant"], ["xc0"])

    def initial_state(self, x_plant, u_trim=None) -> np.ndarray:
        """Return the controller state for a start in ``x_plant``: hold its circle centre and altitude.

        Parameters
        ----------
        x_plant : (13+n,) array_like
            Plant state (:class:`relaxhover.plant.StateLayout`).
        u_trim : object, optional
            Ignored; accepted for interface compatibility (the LQR has no actuator model state).

        Returns
        -------
        (3,) ndarray
            NED reference position, m.
        """
        x_plant = np.asarray(x_plant, dtype=float).reshape(-1)
        if x_plant.shape != (self.plant_layout.nx,):
            raise InputError(f"x_plant must have {self.plant_layout.nx} entries, got {x_plant.shape[0]}")
        return np.array(self._init_fn(x_plant)).reshape(-1)

    def near_target(
        self, x_plant, rate_tol: float = 0.1, tilt_tol_deg: float = 20.0, vz_tol: float = 0.5, rate_floor: float = 1.0
    ):
        """Whether plant states are in the target relaxed hover's regime (NumPy, any leading batch shape).

        True where the body rates are within ``max(rate_tol |Omega_0|, rate_floor)`` of ``Omega_0``, the primary axis
        ``n_0`` is within ``tilt_tol_deg`` of the vertical (the outer loop may tilt it while it flies back to
        the reference) and the NED vertical speed is below ``vz_tol`` (m/s); non-finite states are False.

        Parameters
        ----------
        x_plant : (..., 13+n) array_like
            Plant states (:class:`relaxhover.plant.StateLayout`).
        rate_tol : float
            Relative tolerance of the body rates (FRD), fraction of ``|Omega_0|``.
        tilt_tol_deg : float
            Largest angle between the primary axis ``n_0`` and the vertical, deg.
        vz_tol : float
            Largest NED vertical speed, m/s.
        rate_floor : float
            Smallest rate tolerance, rad/s (a static-hover target has ``|Omega_0| = 0``).

        Returns
        -------
        ndarray of bool
            One flag per state, of the leading shape of ``x_plant``.
        """
        from ..frames import dcm_from_quat_np

        x = np.asarray(x_plant, dtype=float)
        lay = self.plant_layout
        om0, n0 = self.equilibrium.omega_body, self.equilibrium.thrust_axis_body
        with np.errstate(invalid="ignore"):
            m_bg = dcm_from_quat_np(x[..., lay.quaternion_bg])
            n_b = -m_bg[..., :, 2]
            v_down = np.einsum("...j,...j->...", m_bg[..., :, 2], x[..., lay.velocity_body])
            tol = max(rate_tol * float(np.linalg.norm(om0)), rate_floor)
            ok = np.linalg.norm(x[..., lay.omega_body] - om0, axis=-1) <= tol
            ok &= np.einsum("...i,i->...", n_b, n0) >= math.cos(math.radians(tilt_tol_deg))
            ok &= np.abs(v_down) <= vz_tol
        return ok & np.all(np.isfinite(x), axis=-1)

    def deviation(self, x_plant, position_ref=None) -> np.ndarray:
        """LQR state deviation ``dx`` (order ``design.state_names``) of a plant state (NumPy).

        Parameters
        ----------
        x_plant : (13+n,) array_like
            Plant state (:class:`relaxhover.plant.StateLayout`).
        position_ref : 3 floats, optional
            Held reference position, NED, m; default ``self.position_ref``.

        Returns
        -------
        (nx,) ndarray
            ``dx``: rate errors (FRD, rad/s), reduced-attitude error ``e`` (dimensionless), working-rotor
            speed errors (rad/s), NED vertical speed (m/s) and altitude error (m, NED down).
        """
        ref = self.position_ref if position_ref is None else np.asarray(position_ref, dtype=float)
        return np.array(self._dx_fn(np.asarray(x_plant, dtype=float), ref)[0]).reshape(-1)
