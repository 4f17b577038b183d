"""Failure-scheduled relaxed-hover LQR: one :class:`~relaxhover.control.lqr.LqrController` per failure phase.

For a scenario whose rotors fail one after another (e.g. motors 2 and 4 at 1 s, motor 3 at 2 s), the
controller flies each phase with the LQR of the failure set of that phase: the healthy static hover before
the first failure, then the relaxed hover of every failure set in turn. It switches at the failure times
(ideal failure detection: the failure-aware controller knows which rotors have failed, and when). All phases
hold the same reference position, captured at the start.

Controller state ``xc = [s_ref (3, NED, m), t (s)]``: the controller counts its own time from 0 at the
start of the run (``t_{k+1} = t_k + Ts``); phase ``k`` is active for ``t >= T_k - 1e-9 s``, the instant at
which :mod:`relaxhover.failures` applies an abrupt failure at ``T_k``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import InputError
from ..failures import TIME_EPS, validate_failures
from ..plant import StateLayout
from ..vehicle import Vehicle, load_vehicle
from .lqr import DEFAULT_TS, LqrController

__all__ = ["ScheduledLqrController"]


class ScheduledLqrController:
    """Relaxed-hover LQR that switches design at each rotor failure (module docstring).

    Parameters
    ----------
    vehicle : Vehicle or str
        Vehicle (bundled name, file or object).
    failures : iterable
        :class:`relaxhover.failures.MotorFailure`, ``"M@T[:S]"`` strings or tuples (the run's failures;
        1-based motors, times in s).
    gyro_sign : {"physical", "paper"}
        Gyroscopic sign of the design models (must match the simulated plant).
    damping : float or 3 floats, optional
        Gamma, N m s/rad (default the vehicle file's).
    ts : float
        Sample time, s.
    **kw
        Further :class:`relaxhover.control.lqr.LqrController` arguments (weights, outer, limits, objective).

    Attributes
    ----------
    Ts, nxc, step, diag_names
        The :class:`relaxhover.control.PassiveController` interface; ``nxc = 4``. Diagnostics: ``phase``
        (index into ``phases``) and those of the active LQR.
    phases : list of (float, tuple)
        Start time (s) and failure set of each phase (first: ``(0.0, ())``).
    controllers : list of LqrController
        One per phase.
    """

    def __init__(
        self,
        vehicle: Vehicle | str = "minnie",
        failures=(),
        gyro_sign: str = "physical",
        damping=None,
        ts: float = DEFAULT_TS,
        **kw,
    ):
        veh = load_vehicle(vehicle)
        if damping is not None:
            veh = veh.with_damping(damping)
        self.vehicle = veh
        self.n = veh.n_rotors
        fails = validate_failures(failures, self.n)
        times = sorted({float(f.time) for f in fails})
        self.phases = [(0.0, ())]
        for t in times:
            failed = tuple(sorted(int(f.motor) for f in fails if f.time <= t))
            if t <= 0.0:
                self.phases[0] = (0.0, failed)
            else:
                self.phases.append((t, failed))
        self.controllers = []
        for t, failed in self.phases:
            try:
                self.controllers.append(LqrController(veh, failed, gyro_sign, ts=ts, **kw))
            except InputError as exc:
                raise InputError(f"failure phase from {t:g} s: {exc}") from None
        self.gyro_sign = gyro_sign
        self.Ts = float(ts)
        self.nxc = 4
        self.plant_layout = StateLayout(self.n)
        self.u_trim = self.controllers[-1].u_trim
        self.step, self.diag_names = self._build_step()

    def _build_step(self):
        xc = ca.SX.sym("xc", self.nxc)
        x = ca.SX.sym("x_plant", self.plant_layout.nx)
        sticks = ca.SX.sym("sticks", 4)
        s_ref, t = xc[0:3], xc[3]
        u, xc_k, diag = self.controllers[0].step(s_ref, x, sticks)
        phase = ca.SX(0.0)
        for k in range(1, len(self.phases)):
            on = t >= self.phases[k][0] - TIME_EPS
            uk, _, dk = self.controllers[k].step(s_ref, x, sticks)
            u = ca.if_else(on, uk, u)
            diag = ca.if_else(on, dk, diag)
            phase = ca.if_else(on, float(k), phase)
        names = ["phase", *self.controllers[0].diag_names]
        outs = [u, ca.vertcat(xc_k, t + self.Ts), ca.vertcat(phase, diag)]
        fn = ca.Function(
            "lqr_scheduled_step", [xc, x, sticks], outs, ["xc", "x_plant", "sticks"], ["u_cmd", "xc_next", "diag"]
        )
        return fn, names

    def initial_state(self, x_plant, u_trim=None) -> np.ndarray:
        """Return ``[s_ref, 0]``: the start's circle centre (first phase's design) and time 0.

        Parameters
        ----------
        x_plant : (13+n,) array_like
            Plant state at the start (:class:`relaxhover.plant.StateLayout`).
        u_trim : object, optional
            Ignored; accepted for interface compatibility.

        Returns
        -------
        (4,) ndarray
            ``[s_ref (NED, m), t = 0 (s)]``.
        """
        return np.concatenate([self.controllers[0].initial_state(x_plant), [0.0]])
