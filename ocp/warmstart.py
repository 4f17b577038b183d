"""First guess from a feedback law: the closed-loop rollout of the relaxed-hover LQR on the OCP grid.

The failure-aware LQR of :mod:`relaxhover.control.lqr` (reduced attitude, rates and rotor speeds about the
target relaxed hover, duty saturation; Mueller & D'Andrea, ICRA 2014) is applied sample-and-hold on the
OCP's own control grid: ``u_k = law(x_k, s_ref)`` and ``x_{k+1} = F(x_k, u_k)`` with ``F`` the
transcription's integrator (``substeps`` RK4 steps of ``h / substeps``). The guess is therefore
dynamically consistent (all shooting defects zero) and, where the LQR recovers, ends in the relaxed
hover; only the altitude objective and the tight terminal tolerances are left to the NLP. The reference
position is the initial one (``s_ref = controller.initial_state(x0)``), so the rollout holds the altitude
where the failure happens.

Acceptance rule (:func:`lqr_guess`): the rollout is used if every grid state of the last
:data:`TAIL_S` seconds is in the target regime (:meth:`relaxhover.control.LqrController.near_target`);
otherwise the strategy raises :class:`~relaxhover.errors.SolverError` and the caller falls back to the
next strategy.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from relaxhover.errors import InputError, SolverError
from relaxhover.jit import rk4_interval

from .nlp import OcpNlp

__all__ = [
    "TAIL_S",
    "SWITCH_SPIN_FRACTION",
    "closed_loop_rollout",
    "closed_loop_step",
    "lqr_controller",
    "lqr_guess",
    "pulse_then_lqr",
    "tail_intervals",
]

#: The rollout must stay in the target relaxed-hover regime over this final part of the horizon, s.
TAIL_S = 1.0
#: :func:`pulse_then_lqr` tries switch instants where |Omega| >= this fraction of the relaxed-hover spin rate.
SWITCH_SPIN_FRACTION = 0.5


def lqr_controller(nlp: OcpNlp):
    """Build the relaxed-hover LQR of the problem's failure set, gyro sign and damping."""
    from relaxhover.control import LqrController

    pb = nlp.problem
    try:
        return LqrController(vehicle=pb.vehicle, failed=pb.failed, gyro_sign=pb.plant.gyro_sign)
    except InputError as exc:  # no controllable design for this failure set: not a guess, a fallback
        raise SolverError(f"lqr strategy: no LQR design ({exc})") from None


def tail_intervals(problem) -> int:
    """OCP intervals in the last :data:`TAIL_S` of the horizon (at least one), over which a rollout is judged."""
    return max(1, int(np.ceil(TAIL_S / problem.h)))


def closed_loop_step(nlp: OcpNlp, law: ca.Function, current_position: bool = False) -> ca.Function:
    """One OCP interval of ``u = law(x, s)`` held: ``(x, s) -> (x_next, u)``, failed rotors exactly 0.

    ``current_position``: the law's reference is the state's own NED position and ``s`` is ignored.

    Parameters
    ----------
    nlp : OcpNlp
        The OCP (integrator, interval length, failed rotors).
    law : casadi.Function
        ``law(x[13+n], s_ref[3]) -> u[n]`` (duty of every rotor).
    current_position : bool
        Use the state's NED position as the reference instead of ``s``.

    Returns
    -------
    casadi.Function
        ``lqr_rollout_step(x[nx], s[3]) -> (x_next[nx], u[nu])``: one interval of the OCP's integrator with
        the duty ``u`` (capped at 0 for the failed rotors) held; ``s`` the NED reference position, m.
    """
    pb = nlp.problem
    x = ca.SX.sym("x", pb.plant.nx)
    s = ca.SX.sym("s", 3)
    u = law(x, x[pb.plant.layout.position_ned] if current_position else s)
    u = ca.fmin(u, ca.DM(nlp.failed_duty_bound()[:, 0]))
    return ca.Function("lqr_rollout_step", [x, s], [rk4_interval(pb.plant.f, x, u, pb.h, pb.substeps), u])


def closed_loop_rollout(nlp: OcpNlp, law: ca.Function, s_ref, x0=None):
    """States ``(nx, N+1)`` and duties ``(nu, N)`` of ``u_k = law(x_k, s_ref)`` held over each interval.

    ``s_ref=None`` uses the current position as the reference (``law(x_k, s_k)``): no position error, the law
    then only damps the velocity (used after a spin-up that has already fallen far).

    Parameters
    ----------
    nlp : OcpNlp
    law : casadi.Function
        ``law(x[13+n], s_ref[3]) -> u[n]`` (duty of every rotor).
    s_ref : (3,) array or None
        NED reference position of the law, m; None: the current position.
    x0 : (13+n,) array, optional
        Initial state (default: the problem's).

    Returns
    -------
    x : (nx, N+1) ndarray
        Plant states on the OCP grid (:class:`relaxhover.plant.StateLayout` order, SI).
    u : (nu, N) ndarray
        Duty cycles per interval (dimensionless; failed rotors 0).
    """
    pb = nlp.problem
    x0 = pb.x0 if x0 is None else np.asarray(x0, float)
    roll = closed_loop_step(nlp, law, current_position=s_ref is None).mapaccum("lqr_rollout", pb.intervals)
    s_val = np.zeros(3) if s_ref is None else np.asarray(s_ref, float)
    xs, us = roll(x0, ca.repmat(ca.DM(s_val), 1, pb.intervals))
    return np.hstack([x0[:, None], np.array(xs)]), np.array(us)


def lqr_guess(nlp: OcpNlp, controller=None):
    """LQR rollout from ``problem.x0`` and whether it ends in the relaxed hover (module docstring).

    Parameters
    ----------
    nlp : OcpNlp
        The OCP (grid, integrator, initial state).
    controller : relaxhover.control.LqrController, optional
        The relaxed-hover LQR (default: :func:`lqr_controller`); its reference is the initial position
        (``controller.initial_state(x0)``).

    Returns
    -------
    x : (nx, N+1) ndarray
        Plant states of the rollout on the grid (:class:`relaxhover.plant.StateLayout` order, SI).
    u : (nu, N) ndarray
        Its duty cycles per interval (dimensionless).
    info : dict
        ``reached`` (bool, the acceptance rule), ``max_altitude_loss`` (m) and ``terminal_ratio``
        (max |r_i| / tol_i of the rollout's final state).
    """
    pb = nlp.problem
    ctrl = lqr_controller(nlp) if controller is None else controller
    x, u = closed_loop_rollout(nlp, ctrl.law_with_reference, ctrl.initial_state(pb.x0))
    n_tail = tail_intervals(pb)
    ok = bool(np.all(np.isfinite(x)) and np.all(ctrl.near_target(x[:, -n_tail:].T)))
    r = pb.terminal_residual_np(x[:, -1]) if np.all(np.isfinite(x[:, -1])) else np.full(pb.n_terminal, np.inf)
    info = {
        "reached": ok,
        "max_altitude_loss": nlp.max_altitude_loss(x) if ok else None,
        "terminal_ratio": float(np.max(np.abs(r) / pb.tolerance_vector())),
    }
    return x, u, info


def pulse_then_lqr(nlp: OcpNlp, u_open, controller=None, max_switches: int = 24):
    """Open-loop spin-up duty ``u_open (nu, N)`` (e.g. a pulse profile, :mod:`ocp.pulse`), then the LQR.

    From rest the LQR alone does not spin the vehicle up; an open-loop pulse does but leaves it tumbling
    with a tilted axis. This guess holds ``u_open`` up to a switch instant ``t_k`` and the closed-loop LQR
    after it, with the current position as the reference (it only damps the velocity). Up to
    ``max_switches`` instants, evenly spread over those where |Omega| >= :data:`SWITCH_SPIN_FRACTION`
    |Omega_eq|, are tried; of the rollouts that end in the relaxed hover (:func:`lqr_guess`'s rule) the
    one with the least max altitude loss is returned.

    Parameters
    ----------
    nlp : OcpNlp
        The OCP (grid, integrator, initial state).
    u_open : (nu, N) ndarray
        Open-loop duty cycles of all rotors per interval (dimensionless).
    controller : relaxhover.control.LqrController, optional
        The relaxed-hover LQR (default: :func:`lqr_controller`).
    max_switches : int
        Most switch instants tried.

    Returns
    -------
    x, u : ndarray or None
        The guess (None if no switch instant works).
    info : dict
        ``reached``, ``switch_time_s``, ``max_altitude_loss`` (m), ``tried``.
    """
    pb = nlp.problem
    ctrl = lqr_controller(nlp) if controller is None else controller
    x_ol = nlp.rollout(u_open)
    spin = np.linalg.norm(x_ol[pb.plant.layout.omega_body], axis=0)
    n_tail = tail_intervals(pb)
    cand = np.flatnonzero(
        (spin[: pb.intervals - n_tail] >= SWITCH_SPIN_FRACTION * pb.equilibrium.spin_rate)
        & np.all(np.isfinite(x_ol[:, : pb.intervals - n_tail]), axis=0)
    )
    if cand.size > max_switches:
        cand = cand[np.linspace(0, cand.size - 1, max_switches).round().astype(int)]
    best = (None, None, {"reached": False, "switch_time_s": None, "max_altitude_loss": None, "tried": int(cand.size)})
    for k in cand:
        xk = x_ol[:, k]
        xc, uc = closed_loop_rollout(nlp, ctrl.law_with_reference, None, x0=xk)
        x = np.hstack([x_ol[:, :k], xc[:, : pb.intervals - k + 1]])
        u = np.hstack([u_open[:, :k], uc[:, : pb.intervals - k]])
        if not (np.all(np.isfinite(x)) and np.all(ctrl.near_target(x[:, -n_tail:].T))):
            continue
        loss = nlp.max_altitude_loss(x)
        if best[2]["max_altitude_loss"] is None or loss < best[2]["max_altitude_loss"]:
            best = (
                x,
                u,
                {"reached": True, "switch_time_s": float(nlp.t[k]), "max_altitude_loss": loss, "tried": int(cand.size)},
            )
    return best
