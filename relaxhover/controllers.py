"""Controllers by name (a light module: the factories import the controllers only when they build one).

The one registry of ``relaxhover simulate --controller``, :func:`relaxhover.simulate` and the sweep's
``controller`` dimension.

A controller is any object with the interface of :class:`relaxhover.control.PassiveController`: the sample
time ``Ts`` (s), the state size ``nxc``, the CasADi ``step`` Function ``(xc, x, sticks) -> (u, xc', diag)``,
the ``diag_names`` and ``initial_state(x_plant, u_trim)``. Its factory ``factory(vehicle, *, failures,
gyro_sign, params)`` designs it on the nominal ``vehicle`` (its damping is the run's Gamma). A new
controller is one class with that interface and one entry of :data:`CONTROLLERS`, e.g. the failure-aware
LQR::

    CONTROLLERS["lqr"] = ControllerKind(_scheduled_lqr, failure_aware=True, takes_params=False)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from .errors import InputError

__all__ = ["Controller", "ControllerKind", "CONTROLLERS", "build_controller", "controller_kind"]


@runtime_checkable
class Controller(Protocol):
    """The interface of every controller the closed loop flies (the simulator, the batch runner, the sweep).

    Attributes
    ----------
    Ts : float
        Sample time, s.
    nxc : int
        Size of the controller state ``xc``.
    step : casadi.Function
        ``step(xc[nxc], x[13 + n], sticks[4]) -> (u[n], xc_next[nxc], diag)``: the duty command of the ``n``
        motors from the measured plant state (docs/model.md state order; FRD body rates, NED position).
    diag_names : list of str
        Names of the ``diag`` entries (``wls_converged`` is counted by the run's metrics when present).
    """

    Ts: float
    nxc: int
    step: object
    diag_names: list

    def initial_state(self, x_plant, u_trim):
        """Return the controller state at the start of a run.

        Parameters
        ----------
        x_plant : (13 + n,) ndarray
            Plant state (docs/model.md order: FRD velocity and rates, quaternion, NED position, rotor speeds).
        u_trim : (n,) ndarray
            Duty of the motors at the start (the hover trim).

        Returns
        -------
        (nxc,) ndarray
        """
        ...


@dataclass(frozen=True)
class ControllerKind:
    """One registered controller.

    Attributes
    ----------
    factory : callable
        ``factory(vehicle, *, failures, gyro_sign, params) -> controller``.
    failure_aware : bool
        The design depends on the failures and the gyro sign (one controller per failure schedule), not
        only on the vehicle and the parameters.
    takes_params : bool
        It accepts :class:`relaxhover.control.ControllerParams` (``params``); otherwise ``params`` must be None.
    """

    factory: Callable
    failure_aware: bool = False
    takes_params: bool = False


def _passive(vehicle, *, failures=(), gyro_sign="physical", params=None):
    from .control.controller import PassiveController

    return PassiveController(vehicle, params=params)


def _scheduled_lqr(vehicle, *, failures=(), gyro_sign="physical", params=None):
    from .control.lqr_schedule import ScheduledLqrController

    return ScheduledLqrController(vehicle, failures=tuple(failures), gyro_sign=gyro_sign)


#: name -> :class:`ControllerKind`: ``passive`` (the INDI + WLS controller of the paper, failure-agnostic) and
#: ``lqr`` (the failure-aware relaxed-hover LQR, one design per failure phase, docs/lqr.md).
CONTROLLERS: dict[str, ControllerKind] = {
    "passive": ControllerKind(_passive, failure_aware=False, takes_params=True),
    "lqr": ControllerKind(_scheduled_lqr, failure_aware=True, takes_params=False),
}


def controller_kind(name: str) -> ControllerKind:
    """Return the registered controller ``name``.

    Parameters
    ----------
    name : str
        A key of :data:`CONTROLLERS`.

    Returns
    -------
    ControllerKind

    Raises
    ------
    relaxhover.errors.InputError
        For an unknown name.
    """
    if name not in CONTROLLERS:
        raise InputError(f"controller must be one of {', '.join(CONTROLLERS)} or a controller object, got {name!r}")
    return CONTROLLERS[name]


def build_controller(name: str, vehicle, *, failures=(), gyro_sign: str = "physical", params=None):
    """Build the registered controller ``name`` for ``vehicle``.

    Parameters
    ----------
    name : str
        A key of :data:`CONTROLLERS`.
    vehicle : relaxhover.vehicle.Vehicle
        Nominal vehicle (its rotational damping is the design's Gamma, N m s/rad).
    failures : sequence of relaxhover.failures.MotorFailure
        The run's failure schedule (used by failure-aware controllers).
    gyro_sign : {"physical", "paper"}
        Gyro sign of the design model (docs/model.md §M4).
    params : relaxhover.control.ControllerParams, optional
        Parameters of controllers that take them.

    Returns
    -------
    object
        The controller (interface in the module docstring).

    Raises
    ------
    relaxhover.errors.InputError
        Unknown name, or ``params`` for a controller that takes none.
    """
    kind = controller_kind(name)
    if params is not None and not kind.takes_params:
        raise InputError(f"controller_params apply to the passive controller only, not to {name!r}")
    return kind.factory(vehicle, failures=tuple(failures), gyro_sign=gyro_sign, params=params)
