"""Built-in validation: open-loop re-simulation of the optimal control at a much finer step.

The optimal piecewise-constant duty is applied open loop to the relaxhover plant, integrated with
classical RK4 at ``fine`` (default 32) sub-steps per control interval, i.e. 16x finer than the
optimiser's default 2 sub-steps (RK4 global error ~ h^4, so the reference is ~6e4 times more accurate
than the transcription and its own error is negligible in the comparison). The whole run is one
``mapaccum`` call. Reported: max |state error| on the control grid per state block, and the
terminal relaxed-hover residual of the *re-simulated* final state.

Acceptance (``passed``): every terminal residual of the re-simulated state within
:data:`RESIM_FACTOR` times its constraint tolerance (the optimiser enforces 1x on its own trajectory;
the factor allows the transcription's integration error, which is reported separately), and the
re-simulated max altitude loss within :data:`LOSS_ABS` + :data:`LOSS_REL` of the optimiser's:
3 cm + 2 % is the accuracy claimed for a benchmark value, which has to cover the transcription's own RK4
error at the coarsest admissible grid (8 intervals, 16 RK4 steps per revolution).
"""

from __future__ import annotations

import numpy as np

from .problem import TripleFailureProblem

__all__ = ["RESIM_FACTOR", "LOSS_ABS", "LOSS_REL", "resimulate", "validate"]

RESIM_FACTOR = 10.0
LOSS_ABS = 0.03  # m
LOSS_REL = 0.02


def resimulate(problem: TripleFailureProblem, u: np.ndarray, fine: int = 32, x0=None) -> np.ndarray:
    """States ``(nx, N+1)`` of the plant under duty ``u (nu, N)`` held per interval, RK4 ``fine`` sub-steps.

    Parameters
    ----------
    problem : TripleFailureProblem
        The OCP (plant, grid, initial state).
    u : (nu, N) ndarray
        Duty cycles of all rotors per interval (dimensionless).
    fine : int
        RK4 sub-steps per control interval.
    x0 : (nx,) array_like, optional
        Initial plant state (default: the problem's).

    Returns
    -------
    (nx, N+1) ndarray
        Plant states on the control grid (:class:`relaxhover.plant.StateLayout` order, SI).
    """
    pl = problem.plant
    x0 = problem.x0 if x0 is None else np.asarray(x0, float)
    step = pl.rk4(problem.h, fine)
    run = step.mapaccum("resim", problem.intervals)
    xs = np.array(run(x0, np.asarray(u, float)))
    return np.hstack([x0[:, None], xs])


def validate(problem: TripleFailureProblem, x_opt: np.ndarray, u: np.ndarray, fine: int = 32) -> dict:
    """Compare the optimiser's trajectory with the fine re-simulation and check the terminal conditions.

    Parameters
    ----------
    problem : TripleFailureProblem
        The OCP of the trajectory.
    x_opt : (nx, N+1) ndarray
        The optimiser's plant states on the grid (:class:`relaxhover.plant.StateLayout` order, SI).
    u : (nu, N) ndarray
        Its duty cycles per interval (dimensionless), re-simulated open loop.
    fine : int
        RK4 sub-steps per interval of the re-simulation.

    Returns
    -------
    dict
        ``resim_error`` (max abs per block: velocity m/s, omega rad/s, quaternion -, position m,
        rotor speed rad/s), ``resim_terminal_residual`` (unscaled, order of
        :meth:`TripleFailureProblem.terminal_residual`), ``resim_terminal_ratio`` (max |r_i|/tol_i),
        ``resim_max_altitude_loss``, ``passed``; also ``resim_substeps_per_interval`` (``fine``) and ``states``
        (the re-simulated states ``(nx, N+1)``).
    """
    lay = problem.plant.layout
    xr = resimulate(problem, u, fine)
    err = np.abs(xr - x_opt)
    blocks = {
        "velocity_body": lay.velocity_body,
        "omega_body": lay.omega_body,
        "quaternion_bg": lay.quaternion_bg,
        "position_ned": lay.position_ned,
        "rotor_speed": lay.rotor_speed,
    }
    res_err = {k: float(np.max(err[s])) for k, s in blocks.items()}
    r = problem.terminal_residual_np(xr[:, -1])
    ratio = float(np.max(np.abs(r) / problem.tolerance_vector()))
    iz = lay.position_ned.start + 2
    loss_r = float(np.max(xr[iz] - xr[iz, 0]))
    loss_o = float(np.max(x_opt[iz] - x_opt[iz, 0]))
    ok = ratio <= RESIM_FACTOR and abs(loss_r - loss_o) <= LOSS_ABS + LOSS_REL * abs(loss_o)
    return {
        "resim_substeps_per_interval": int(fine),
        "resim_error": res_err,
        "resim_terminal_residual": r.tolist(),
        "resim_terminal_ratio": ratio,
        "resim_max_altitude_loss": loss_r,
        "passed": bool(ok),
        "states": xr,
    }
