"""The controllers a survivability sweep can fly, by name (the ``controller`` dimension).

The names are those of :data:`relaxhover.controllers.CONTROLLERS`, the one registry that ``relaxhover
simulate --controller`` uses too, so a controller registered there can be swept without a change here.
A factory ``factory(vehicle, *, failures, gyro_sign)`` returns the controller designed on the nominal
``vehicle`` (its damping is the run's Gamma), or, for ``passive``, the name of the batch runner's shared
passive controller (one per vehicle and process).
"""

from __future__ import annotations

from relaxhover.controllers import CONTROLLERS as REGISTERED
from relaxhover.controllers import build_controller
from relaxhover.errors import InputError

__all__ = ["CONTROLLERS", "controller_factory", "passive_controller"]

#: The controller names of the sweep (:data:`relaxhover.controllers.CONTROLLERS`).
CONTROLLERS: tuple = tuple(REGISTERED)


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


def controller_factory(name: str):
    """Return the factory of the controller ``name``.

    Parameters
    ----------
    name : str
        One of :data:`CONTROLLERS`.

    Returns
    -------
    callable
        ``factory(vehicle, *, failures, gyro_sign)``: :func:`passive_controller` for ``passive``, else the
        registered design (:func:`relaxhover.controllers.build_controller`): vehicle with the run's damping
        Gamma (N m s/rad), the run's failures (1-based motor, time in s) and gyro sign (docs/model.md §M4).

    Raises
    ------
    relaxhover.errors.InputError
        For an unknown name.
    """
    if name not in REGISTERED:
        raise InputError(f"unknown controller {name!r} (choose from {', '.join(CONTROLLERS)})")
    if name == "passive":
        return passive_controller

    def factory(vehicle, *, failures=(), gyro_sign="physical"):
        return build_controller(name, vehicle, failures=failures, gyro_sign=gyro_sign)

    return factory
