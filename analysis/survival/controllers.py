"""The controllers a survivability sweep can fly, by name (the ``controller`` dimension).

Each factory ``factory(vehicle, *, failures, gyro_sign)`` returns a controller with the
:class:`relaxhover.control.PassiveController` interface (``Ts``, ``nxc``, ``step``, ``diag_names``,
``initial_state``) designed on the nominal ``vehicle`` (its damping is the run's Gamma), or the name
``"passive"`` of the batch runner's shared passive controller. A new controller is one factory and one
entry of :data:`CONTROLLERS`.
"""

from __future__ import annotations

from relaxhover.errors import InputError

__all__ = ["CONTROLLERS", "controller_factory", "passive_controller", "lqr_controller"]


def passive_controller(vehicle, *, failures=(), gyro_sign="physical"):
    """Select the passive INDI + WLS controller of the paper (failure-agnostic: ``failures``, ``gyro_sign`` unused).

    Parameters
    ----------
    vehicle : relaxhover.vehicle.Vehicle
        Nominal vehicle of the run (unused: the batch runner builds the shared passive controller).
    failures : sequence of relaxhover.failures.MotorFailure
        The run's failures (unused).
    gyro_sign : {"physical", "paper"}
        The run's gyro sign (unused).

    Returns
    -------
    str
        ``"passive"``, the batch runner's name of its shared passive controller.
    """
    return "passive"


def lqr_controller(vehicle, *, failures=(), gyro_sign="physical"):
    """Build the failure-aware LQR scheduled over the failure phases of the run.

    :class:`relaxhover.control.ScheduledLqrController`: one relaxed-hover LQR per failure set, switching at
    the failure times of ``failures`` (ideal failure detection); the healthy static hover before them.

    Parameters
    ----------
    vehicle : relaxhover.vehicle.Vehicle
        Nominal vehicle with the run's damping Gamma (the design model).
    failures : sequence of relaxhover.failures.MotorFailure
        The run's failures (1-based motor, time in s); each failure time starts a new phase.
    gyro_sign : {"physical", "paper"}
        Sign of the rotor gyroscopic moment of the design model (docs/model.md §M4).

    Returns
    -------
    relaxhover.control.ScheduledLqrController
        The scheduled LQR (sample time ``Ts``, s).
    """
    from relaxhover.control import ScheduledLqrController

    return ScheduledLqrController(vehicle, failures=tuple(failures), gyro_sign=gyro_sign)


#: Controller registry: name -> factory (see the module docstring).
CONTROLLERS: dict = {"passive": passive_controller, "lqr": lqr_controller}


def controller_factory(name: str):
    """Return the controller factory registered as ``name`` in :data:`CONTROLLERS`."""
    if name not in CONTROLLERS:
        raise InputError(f"unknown controller {name!r} (choose from {', '.join(CONTROLLERS)})")
    return CONTROLLERS[name]
