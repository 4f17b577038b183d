"""The controller registry: one list of names for the CLI, simulate and the sweep; one line adds a controller."""

import casadi as ca
import numpy as np
import pytest

from relaxhover import simulate
from relaxhover.control import PassiveController, ScheduledLqrController
from relaxhover.controllers import CONTROLLERS, Controller, ControllerKind, build_controller
from relaxhover.errors import InputError
from relaxhover.trim import hover_trim
from relaxhover.vehicle import load_vehicle


class HoldTrim:
    """A controller with the registry's interface that holds the healthy hover-trim duty (no feedback)."""

    Ts = 0.0025
    nxc = 1
    diag_names = ["wls_converged"]

    def __init__(self, vehicle):
        u = hover_trim(vehicle).duty
        xc, x, s = ca.SX.sym("xc", 1), ca.SX.sym("x", 13 + vehicle.n_rotors), ca.SX.sym("s", 4)
        self.step = ca.Function("hold_step", [xc, x, s], [ca.DM(u), xc, ca.DM([1.0])])

    def initial_state(self, x, u):
        return np.zeros(1)


def test_the_cli_and_the_sweep_offer_the_registered_names():
    from analysis.survival.plan import DIMENSIONS
    from relaxhover.cli import build_parser

    sim = build_parser()._subparsers._group_actions[0].choices["simulate"]
    choices = next(a.choices for a in sim._actions if a.dest == "controller")
    assert list(choices) == list(CONTROLLERS)
    assert DIMENSIONS["controller"].choices == tuple(CONTROLLERS)


def test_build_controller_gives_the_registered_classes():
    veh = load_vehicle("minnie").with_damping(0.0019)
    assert isinstance(build_controller("passive", veh), PassiveController)
    lqr = build_controller("lqr", veh, failures=(), gyro_sign="paper")
    assert isinstance(lqr, ScheduledLqrController) and lqr.Ts == PassiveController(veh).Ts
    for ctrl in (PassiveController(veh), lqr, HoldTrim(veh)):
        assert isinstance(ctrl, Controller)  # the protocol of the loop
    assert not isinstance(object(), Controller)
    with pytest.raises(InputError, match="controller must be one of"):
        build_controller("pid", veh)
    with pytest.raises(InputError, match="passive controller only"):
        build_controller("lqr", veh, params=object())


def test_one_registry_line_adds_a_controller_to_simulate(monkeypatch):
    """Registered under a new name, the hover-trim hold flies in simulate: with no failure it hovers (the
    trim holds the altitude to the integration error over 0.5 s; 1 mm)."""
    monkeypatch.setitem(CONTROLLERS, "hold", ControllerKind(lambda vehicle, **kw: HoldTrim(vehicle)))
    res = simulate(duration=0.5, failures=(), controller="hold")
    assert res.meta["options"]["controller"] == "hold"
    np.testing.assert_allclose(res.position_ned[-1], res.position_ned[0], atol=1e-3)
    np.testing.assert_array_equal(res.duty_command[-1], hover_trim(load_vehicle("minnie")).duty)
