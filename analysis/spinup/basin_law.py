"""Where a single-rotor spin-up can start: the basin of a quasi-static spin-up law (rates subsystem).

Why the physical-sign spin-up from hover is hard (``docs/ocp-from-hover.md``, "The rotor resonance") is a statement
about the body rates alone: they and the rotor speeds form a closed subsystem
(:func:`relaxhover.plant.rotational_dynamics`). This module measures it with a simple feedback law, run
in closed loop on that subsystem for a grid of initial rates:

* :func:`precession_frequency`: the body-frame precession rates of (p, q) about the torque-free point,
  ``nu_x = ((I_z - I_yy) r - sigma h) / I_xx`` and ``nu_y = ((I_z - I_xx) r - sigma h) / I_yy``
  (``p_dot = -nu_x q``, ``q_dot = nu_y p`` plus the thrust moment and damping; products of inertia
  neglected; ``h = sum_i s_i J_i w_i`` the rotors' angular momentum along z_b, ``sigma`` the gyro factor
  of :func:`relaxhover.plant.gyro_factor`). Where they have opposite signs the (p, q) motion is
  hyperbolic: the resonance band the physical spin-up must cross.
* :func:`polhode_ratio`: ``2 E I_mid / |I Omega|^2`` of the body alone (``I_mid`` its intermediate
  principal moment): below 1 a free rigid body keeps spinning about its major axis (the yaw axis z_b for a
  flat multirotor) with the sign of r kept; above 1 it turns about the minor axis.
* :func:`quasi_static_speed`: the working rotor's speed at which the forced (p, q) response to its thrust
  moment has the amplitude ``A``: ``arm k w^2 = A (|I_z - I| |r| - beta J w)`` (``I`` the mean of
  ``I_xx, I_yy``, ``beta = +1`` when the rotor's gyroscopic moment cancels the yaw term, i.e. the physical
  sign).
* :func:`spinup_basin`: the law ``w_ref = quasi_static_speed(r)`` (the relaxed-hover speed once
  ``|r| >= |r_eq|``), low-passed with time constant ``tau``, duty = steady duty of ``w_ref`` plus a
  proportional term; RK4 at ``dt`` compiled into one CasADi ``fold`` over time and ``map`` over the
  initial states. An initial state counts as spun up when ``|r(T)| >= fraction * |r_eq|`` with the sign of
  ``r_eq``.

A spin about body x with ``p q < 0`` helps: it adds ``(I_xx - I_yy) p q < 0`` to the yaw torque, so the
law spins up from slower yaw rates there than from ``p = q = 0``. Whether that region can be reached
from hover is the subject of ``docs/ocp-from-hover.md``.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np

from relaxhover.equilibrium import solve_equilibrium
from relaxhover.errors import InputError
from relaxhover.io import load_npz, save_npz
from relaxhover.jit import rk4_interval
from relaxhover.plant import gyro_factor, rotational_dynamics, steady_duty
from relaxhover.vehicle import Vehicle, load_vehicle

__all__ = ["SpinupBasin", "polhode_ratio", "precession_frequency", "quasi_static_speed", "spinup_basin"]


def precession_frequency(vehicle: Vehicle, omega, w, sigma: float):
    """Body-frame precession rates ``(nu_x, nu_y)`` of (p, q), rad/s (module docstring).

    Parameters
    ----------
    vehicle : Vehicle
        Inertia and rotor spin senses and inertias.
    omega : (3,) array_like
        Body rates [p, q, r], rad/s, FRD.
    w : (n,) array_like
        Rotor speeds, rad/s, motor order.
    sigma : float
        Gyro factor (-1 physical, +1 paper).

    Returns
    -------
    nu_x, nu_y : float
        Precession rates, rad/s.
    """
    iv = np.asarray(vehicle.inertia, float)
    h = float(np.dot(vehicle.rotors.spin * vehicle.rotors.inertia, np.asarray(w, float)))
    r = float(omega[2])
    return ((iv[2, 2] - iv[1, 1]) * r - sigma * h) / iv[0, 0], ((iv[2, 2] - iv[0, 0]) * r - sigma * h) / iv[1, 1]


def polhode_ratio(vehicle: Vehicle, omega) -> float:
    """``2 E I_mid / |I Omega|^2`` of the rigid body alone (< 1: turning about the major axis).

    Parameters
    ----------
    vehicle : Vehicle
        Its inertia tensor (body FRD, kg m^2) is used.
    omega : (3,) array_like
        Body rates [p, q, r], rad/s, FRD.

    Returns
    -------
    float
        The ratio, dimensionless.
    """
    iv = np.asarray(vehicle.inertia, float)
    om = np.asarray(omega, float)
    lb = iv @ om
    i_mid = float(np.sort(np.linalg.eigvalsh(iv))[1])
    return float(om @ lb * i_mid / (lb @ lb))


def _law_constants(vehicle: Vehicle, working: int, sigma: float, r_sign: float) -> dict:
    iv = np.asarray(vehicle.inertia, float)
    rot = vehicle.rotors
    i_m = 0.5 * (iv[0, 0] + iv[1, 1])
    return {
        "a": float(np.hypot(*rot.position[working, :2]) * rot.thrust_coefficient[working]),
        "c": float(abs(iv[2, 2] - i_m)),
        "bj": float(sigma * rot.spin[working] * r_sign * rot.inertia[working]),  # beta * J
    }


def quasi_static_speed(vehicle: Vehicle, working: int, r, amplitude: float, sigma: float, r_sign: float = -1.0):
    """Rotor speed (rad/s) whose forced (p, q) amplitude is ``amplitude`` (rad/s) at yaw rate ``r``.

    Solves ``a w^2 + A beta J w - A c |r| = 0`` for ``w >= 0`` with ``a = arm k`` (the working rotor's
    moment arm about the CG times its thrust coefficient), ``c = |I_z - I|`` and ``beta = sigma s r_sign``;
    ``|r|`` is taken as 0 on the wrong side of zero (sign opposite to ``r_sign``), which gives ``w = 0`` for
    ``beta = +1`` (physical sign) and ``A J / a`` for ``beta = -1``. Works on numbers and CasADi expressions.

    Parameters
    ----------
    vehicle : Vehicle
        Inertia, rotor positions, thrust coefficients, spin senses and inertias.
    working : int
        0-based index of the working rotor.
    r : float or casadi expression
        Yaw rate, rad/s (FRD).
    amplitude : float
        A, rad/s.
    sigma : float
        Gyro factor.
    r_sign : float
        Sign of the relaxed hover's yaw rate.

    Returns
    -------
    float or casadi expression
        Rotor speed ``w >= 0``, rad/s (a CasADi expression if ``r`` is one).
    """
    k = _law_constants(vehicle, working, sigma, r_sign)
    big_r = ca.fmax(r_sign * r, 0) if isinstance(r, ca.SX | ca.MX) else max(r_sign * float(r), 0.0)
    b = amplitude * k["bj"]
    disc = b * b + 4 * k["a"] * amplitude * k["c"] * big_r
    return (-b + (ca.sqrt(disc) if isinstance(disc, ca.SX | ca.MX) else np.sqrt(disc))) / (2 * k["a"])


@dataclasses.dataclass
class SpinupBasin:
    """Result of :func:`spinup_basin`: ``spun_up[i, j, k]`` for ``r0[i]``, ``pq[j]``, ``phase[k]``."""

    r0: np.ndarray
    pq: np.ndarray
    phase: np.ndarray
    spun_up: np.ndarray
    final_omega: np.ndarray
    meta: dict

    def table(self) -> str:
        """Fraction of the (p, q) phases that spin up, rows r0, columns |(p, q)|."""
        head = "r0 [rad/s] \\ |(p,q)| [rad/s] " + " ".join(f"{m:6.1f}" for m in self.pq)
        rows = [
            f"{r:28.1f} " + " ".join(f"{f:6.2f}" for f in self.spun_up[i].mean(axis=1)) for i, r in enumerate(self.r0)
        ]
        return "\n".join([head, *rows])

    def to_npz(self, path):
        """Write ``path`` (.npz) and its ``.meta.json`` atomically."""
        return save_npz(
            path,
            {
                "r0": self.r0,
                "pq": self.pq,
                "phase": self.phase,
                "spun_up": self.spun_up,
                "final_omega": self.final_omega,
            },
            self.meta,
        )

    @classmethod
    def from_npz(cls, path) -> SpinupBasin:
        """Load a basin written by ``to_npz`` (npz + meta.json) from ``path``."""
        a, meta = load_npz(path)
        return cls(a["r0"], a["pq"], a["phase"], a["spun_up"].astype(bool), a["final_omega"], meta)


def spinup_basin(
    vehicle="minnie",
    failed=(2, 3, 4),
    gyro_sign: str = "physical",
    r0=(-3.0, -6.0, -10.0, -16.0),
    pq=(0.0, 10.0, 20.0),
    phases=8,
    w0: float = 0.0,
    amplitude: float = 25.0,
    tau: float = 0.3,
    gain: float = 1e-3,
    duration: float = 8.0,
    dt: float = 1e-3,
    fraction: float = 0.5,
) -> SpinupBasin:
    """Closed-loop run of the quasi-static law (module docstring) from a grid of initial rates.

    Parameters
    ----------
    vehicle : Vehicle or str
        Vehicle (bundled name, file or object).
    failed : tuple of int
        1-based failed motors (duty 0, stopped at t = 0); exactly one rotor must remain.
    gyro_sign : {"physical", "paper"}
        Gyroscopic sign of the rates subsystem.
    r0, pq : sequences of float
        Initial yaw rates and (p, q) magnitudes, rad/s (FRD).
    phases : int or sequence of float
        Directions of (p, q): that many evenly spaced from 0 (p > 0, q = 0), or the angles themselves
        (rad, from the p axis towards q).
    w0 : float
        Initial speed of the working rotor, rad/s.
    amplitude, tau : float
        A (rad/s) and the low-pass time constant (s) of the law.
    gain : float
        Duty per rad/s of rotor-speed error.
    duration, dt : float
        Run length and RK4 step, s.
    fraction : float
        Spun up: ``|r(T)| >= fraction |r_eq|`` with the sign of ``r_eq``.

    Returns
    -------
    SpinupBasin
        ``spun_up`` and the final body rates over the grid, with the run settings in ``meta``.
    """
    veh = load_vehicle(vehicle)
    n = veh.n_rotors
    failed = tuple(int(f) for f in failed)
    working = [i for i in range(n) if i + 1 not in failed]
    if len(working) != 1 or any(not 1 <= f <= n for f in failed):
        raise InputError(f"the spin-up basin needs exactly one working rotor of {n}, got failed={failed}")
    if duration <= 0 or dt <= 0 or tau <= 0:
        raise InputError("duration, dt and tau must be positive")
    j = working[0]
    sigma = gyro_factor(gyro_sign)
    eq = solve_equilibrium(veh, failed=failed, gyro_sign=gyro_sign)
    r_eq, w_eq = float(eq.omega_body[2]), float(eq.rotor_speed[j])
    r_sign = float(np.sign(r_eq))
    m = veh.motor
    # state: p, q, r, rotor speeds, filtered reference speed
    x = ca.SX.sym("x", 4 + n)

    def f(x):
        om, w, wf = x[:3], x[3 : 3 + n], x[3 + n]
        wq = quasi_static_speed(veh, j, om[2], amplitude, sigma, r_sign)
        wq = ca.if_else(r_sign * om[2] < abs(r_eq), ca.fmin(wq, w_eq), w_eq)
        duty = ca.fmin(ca.fmax(steady_duty(veh, ca.repmat(wf, n, 1))[j] + gain * (wf - w[j]), m.duty_min), m.duty_max)
        u = ca.vertcat(*[duty if i == j else 0.0 for i in range(n)])
        om_dot, w_dot, _ = rotational_dynamics(veh, om, w, u, sigma=sigma)
        return ca.vertcat(om_dot, w_dot, (wq - wf) / tau)

    step = ca.Function("basin_step", [x], [rk4_interval(lambda xk, _u: f(xk), x, None, dt, 1)])
    n_steps = int(round(duration / dt))
    xs = ca.MX.sym("x0", 4 + n)
    final = ca.Function("basin_final", [xs], [step.fold(n_steps)(xs)])
    r0 = np.asarray(r0, float)
    pq = np.asarray(pq, float)
    phase = np.arange(phases) * 2 * np.pi / phases if np.ndim(phases) == 0 else np.asarray(phases, float).ravel()
    rr, mm, ph = np.meshgrid(r0, pq, phase, indexing="ij")
    x0 = np.zeros((4 + n, rr.size))
    x0[0], x0[1], x0[2] = (mm * np.cos(ph)).ravel(), (mm * np.sin(ph)).ravel(), rr.ravel()
    x0[3 + j] = x0[3 + n] = w0
    xf = np.array(final.map(rr.size, "thread", 2)(x0))
    om_f = xf[:3].T.reshape(rr.shape + (3,))
    ok = np.isfinite(om_f).all(axis=-1) & (r_sign * om_f[..., 2] >= fraction * abs(r_eq))
    meta = {
        "vehicle": veh.name,
        "failed": list(failed),
        "gyro_sign": gyro_sign,
        "amplitude": amplitude,
        "tau": tau,
        "gain": gain,
        "duration": duration,
        "dt": dt,
        "fraction": fraction,
        "w0": w0,
        "r_eq": r_eq,
        "w_eq": w_eq,
    }
    return SpinupBasin(r0, pq, phase, ok, om_f, meta)
