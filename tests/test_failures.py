"""Failure-factor model (docs/model.md §M11) and scenario/stick definitions."""

import casadi as ca
import numpy as np
import pytest

from relaxhover.control import ControllerParams
from relaxhover.control.position import velocity_command
from relaxhover.errors import InputError
from relaxhover.failures import (
    ABRUPT_SLEW,
    MotorFailure,
    failure_arrays,
    failure_factor_np,
    parse_failure,
    validate_failures,
)
from relaxhover.scenarios import SCENARIOS, StickSchedule, get_scenario, square_sticks


def test_parse_failure_forms():
    """Accepted ``M@T[:SLEW]`` forms and one InputError for each malformed one."""
    assert parse_failure("3@2.0") == MotorFailure(3, 2.0, None)
    assert parse_failure(" 3 @ 2 : 0.2 ") == MotorFailure(3, 2.0, 0.2)
    for bad in ("3", "3@", "@2", "x@1", "3@t", "3@1:", "3@1:0", "3@1:-1", "3@-1", "3@inf", "3@1@2", "3@1:2:3"):
        with pytest.raises(InputError):
            parse_failure(bad)


def test_validate_failures_checks_motors():
    """Unknown or repeated motors are rejected; failures are sorted by time, then motor."""
    with pytest.raises(InputError, match="unknown motor 5"):
        validate_failures(["5@1"], 4)
    with pytest.raises(InputError, match="unknown motor 0"):
        validate_failures([(0, 1.0)], 4)
    with pytest.raises(InputError, match="twice"):
        validate_failures(["2@1", "2@3"], 4)
    out = validate_failures(["3@2", (2, 1.0), MotorFailure(4, 1.0, 0.5)], 4)
    assert [f.motor for f in out] == [2, 4, 3]  # sorted by time, then motor


def test_failure_factor_closed_form():
    """Failure factor f(t) against its closed form (abrupt and ramped)."""
    times, slews = failure_arrays([MotorFailure(2, 1.0), MotorFailure(3, 2.0, 0.2)], 4)
    assert slews[1] == ABRUPT_SLEW and slews[0] == 0.0 and slews[3] == 0.0
    t = np.array([0.0, 0.999, 1.0, 1.0 - 1e-12, 1.5, 2.0, 3.0, 4.5, 7.0, 8.0])
    f = failure_factor_np(t, times, slews)
    # healthy motors stay at exactly 1 at all times
    np.testing.assert_array_equal(f[:, [0, 3]], 1.0)
    # abrupt: 1 before T, 0 from T on (T up to 1 ns of rounding counts as failed)
    np.testing.assert_array_equal(f[:, 1], [1, 1, 0, 0, 0, 0, 0, 0, 0, 0])
    # ramp at 0.2 /s from 2 s: f = 1 - 0.2 (t - 2), clipped to [0, 1]; the 1 ns shift changes f by 2e-10
    expect = np.clip(1 - 0.2 * (t - 2.0), 0, 1)
    np.testing.assert_allclose(f[:, 2], expect, atol=1e-9)


def test_scenarios_match_the_model():
    """The named scenarios have the failures and damping of docs/model.md §M13."""
    fig7 = get_scenario("fig7")
    assert {(f.motor, f.time, f.slew) for f in fig7.failures} == {(2, 1.0, None), (4, 1.0, None), (3, 2.0, None)}
    assert fig7.damping == 0.0019
    assert get_scenario("square").damping == 2.898e-3
    assert {f.motor for f in get_scenario("triple-simultaneous").failures} == {2, 3, 4}
    assert set(SCENARIOS) == {"hover", "double", "fig7", "triple-simultaneous", "square"}
    with pytest.raises(InputError, match="unknown scenario"):
        get_scenario("loop")


def test_square_sticks_zero_order_hold():
    """Square sticks: zero-order hold, and the velocity command they produce."""
    s = square_sticks()
    v = s.at([0.0, 4.999, 5.0, 7.4, 7.5, 10.0, 12.6, 15.0, 20.0, 30.0])
    np.testing.assert_allclose(v[:, 0], 0.365 * np.array([0, 0, 1, 1, 0, 0, 0, -1, 0, 0]))
    np.testing.assert_allclose(v[:, 1], 0.365 * np.array([0, 0, 0, 0, 0, -1, 0, 0, 1, 0]))
    np.testing.assert_array_equal(v[:, 2:], 0.0)
    # the velocity the position loop commands from these sticks (docs/model.md §M13, §M16): quadratic
    # shaping, |V| = velxymax * |stick|^2 = 15 * 0.365^2 = 1.998 m/s, East, North, West, South in turn
    p = ControllerParams()
    st = ca.SX.sym("st", 4)
    vcmd = ca.Function("vcmd", [st], [velocity_command(p, st)])
    legs = s.at([6.0, 11.0, 16.0, 21.0])
    v_ned = np.array([np.array(vcmd(row)).ravel() for row in legs])
    speed = p.velxymax * 0.365**2
    np.testing.assert_allclose(v_ned, speed * np.array([[0, 1, 0], [1, 0, 0], [0, -1, 0], [-1, 0, 0]]), atol=1e-12)
    np.testing.assert_allclose(speed, 2.0, atol=2e-3)  # the paper's 2 m/s square (Fig. 9), 3 digits
    with pytest.raises(InputError):
        StickSchedule([0.0, 0.0], np.zeros((2, 4)))
    with pytest.raises(InputError):
        StickSchedule([0.0], [[2.0, 0, 0, 0]])
