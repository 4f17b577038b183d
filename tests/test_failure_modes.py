"""Failure modes brake, coast and prop-loss (docs/model.md §M11): grammar, closed forms, invariants."""

import casadi as ca
import numpy as np
import pytest
from numpy.testing import assert_allclose

from relaxhover.errors import InputError
from relaxhover.failures import FAILURE_MODES, MotorFailure, failure_modes, parse_failure
from relaxhover.plant import ParametricPlant, Plant
from relaxhover.simulate import simulate
from relaxhover.vehicle import load_vehicle, parse_vehicle

VEH = load_vehicle("minnie")
J, D_COEF = 2.6e-6, 9.9e-9
KT, RES, VBAT = 5.6172e-3, 0.32, 22.2


def test_parse_failure_with_modes():
    """``M@T[:SLEW][:MODE]``: the mode after the slew, a default mode, one error line for each bad form."""
    assert parse_failure("3@2:coast") == MotorFailure(3, 2.0, None, "coast")
    assert parse_failure("3@2:0.2:coast") == MotorFailure(3, 2.0, 0.2, "coast")
    assert parse_failure("3@2:prop_loss").mode == "prop-loss"
    assert parse_failure("3@2", default_mode="coast").mode == "coast"
    assert parse_failure("3@2:brake", default_mode="coast").mode == "brake"
    assert str(parse_failure("3@2:0.2:coast")) == "3@2:0.2:coast" and str(parse_failure("3@2")) == "3@2"
    for bad, msg in (
        ("3@2:coast:0.2", "slew before the mode"),
        ("3@2:coast:brake", "more than one"),
        ("3@2:spin", "neither a slew nor a failure mode"),
        ("3@2:0.2:prop-loss", "abrupt"),
    ):
        with pytest.raises(InputError, match=msg):
            parse_failure(bad)
    assert failure_modes([MotorFailure(2, 1.0, mode="coast")], 4) == ("brake", "coast", "brake", "brake")


def _failed_rotor_rate(mode, w, u=0.0):
    """Rotor-2 acceleration of a Plant whose motor 2 failed in ``mode`` (the others at rest)."""
    plant = Plant(VEH, failed_modes={2: mode})
    x = np.zeros(plant.nx)
    x[6] = 1.0
    x[13 + 1] = w
    duty = np.array([0.0, u, 0.0, 0.0])
    return float(plant.f(x, duty)[13 + 1]), plant, x, duty


def test_coast_spin_down_closed_form():
    """A coasting rotor (no motor torque, no friction) obeys J w' = -d w^2: w = w0 / (1 + d w0 t / J)."""
    w0, dt, steps = 1000.0, 1e-3, 500
    plant = Plant(VEH, failed_modes={2: "coast"})
    step = plant.rk4(dt)
    x = np.zeros(plant.nx)
    x[6] = 1.0
    x[13 + 1] = w0
    for _ in range(steps):
        x = np.array(step(x, np.zeros(4))).ravel()
    t = dt * steps
    # RK4 at 1 ms on a rotor whose time scale is J / (d w0) = 0.26 s: error far below 1e-6 relative
    assert_allclose(x[13 + 1], w0 / (1 + D_COEF * w0 * t / J), rtol=1e-8)
    # and the duty does not matter once the motor torque is gone
    assert _failed_rotor_rate("coast", 800.0, u=1.0)[0] == pytest.approx(-D_COEF * 800.0**2 / J, rel=1e-12)


def test_brake_and_prop_loss_rotor_laws():
    """Braking: back-EMF plus drag at duty 0; a lost propeller: an unloaded bell of inertia J_b."""
    w = 700.0
    assert _failed_rotor_rate("brake", w)[0] == pytest.approx(-(KT * KT / RES) * w / J - D_COEF * w**2 / J, rel=1e-12)
    jb = VEH.rotors.bell_inertia[1]
    assert jb == pytest.approx(0.25 * J)
    rate, plant, x, duty = _failed_rotor_rate("prop-loss", w, u=0.5)
    assert rate == pytest.approx((KT / RES) * (0.5 * VBAT - KT * w) / jb, rel=1e-12)
    # no thrust and no drag torque from it: the body force is zero with only that rotor turning
    xdot = np.array(plant.f(x, duty)).ravel()
    assert_allclose(xdot[0:3], [0.0, 0.0, VEH.gravity], atol=1e-12)


def test_yaw_reaction_by_mode():
    """The body feels -s (tau + J w') e_z: the braking torque with brake, nothing but drag... with coast.

    With coast the rotor's drag acts on the air only, so the body's yaw acceleration from a coasting rotor is
    zero (no motor torque, no friction); with brake it is the motor's braking torque over I_zz.
    """
    w = 900.0
    for mode, expected_torque in (("coast", 0.0), ("brake", -(KT * KT / RES) * w)):
        _, plant, x, duty = _failed_rotor_rate(mode, w)
        xdot = np.array(plant.f(x, duty)).ravel()
        moment = VEH.inertia @ xdot[3:6]  # at rest: no gyroscopic or Euler terms
        # rotor 2 (spin -1) at (0.0795, 0.099): thrust lever arms (-y T, x T); about z -s (tau + J w') = the motor
        # torque (its braking) with brake, 0 with coast
        thrust = 1.06e-6 * w**2
        assert_allclose(moment, [-0.099 * thrust, 0.0795 * thrust, expected_torque], rtol=1e-9, atol=1e-15)


def test_parametric_plant_modes_match_plant():
    """The closed-loop plant with the failure factor 0 equals the Plant with the rotor failed, for each mode."""
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.normal(size=3), rng.normal(size=3) * 5, [1, 0, 0, 0], rng.normal(size=3), [900, 950,
                        1000, 1050]])  # fmt: skip
    x[6:10] = x[6:10] / np.linalg.norm(x[6:10])
    u = np.array([0.3, 0.6, 0.2, 0.4])
    for mode in FAILURE_MODES:
        modes = ("brake", mode, "brake", "brake")
        pp = ParametricPlant(VEH, modes)
        theta = pp.theta("physical")
        fac = ca.DM([1.0, 0.0, 1.0, 1.0])
        got = np.array(ca.evalf(pp.xdot(ca.DM(x), pp.applied_duty(ca.DM(u), fac), ca.DM(theta), fac))).ravel()
        u_plant = u.copy() if mode == "prop-loss" else u * np.array(fac).ravel() ** 2
        ref = np.array(Plant(VEH, failed_modes={2: mode}).f(x, u_plant)).ravel()
        assert_allclose(got, ref, rtol=1e-12, atol=1e-12)


def test_closed_loop_coast_and_prop_loss():
    """Closed loop: a coasting rotor follows the closed form; a lost propeller's bell spins on the duty."""
    k0 = int(round(0.5 / 0.0025))
    errors = []
    for rate in (1200.0, 2400.0):
        coast = simulate(scenario="hover", failures=["2@0.5:coast"], duration=0.8, damping=0.0019, plant_rate=rate)
        w0 = coast.motor_speed[k0, 1]
        t = coast.t[k0:] - coast.t[k0]
        errors.append(np.max(np.abs(coast.motor_speed[k0:, 1] / (w0 / (1 + D_COEF * w0 * t / J)) - 1)))
        assert np.all(coast.duty_applied[k0 + 1 :, 1] == 0.0)
    # Heun's global error on the drag's 0.26 s time scale: about 1e-6 at 1200 Hz, second order in the step
    assert errors[1] < 5e-7
    assert 3.5 < errors[0] / errors[1] < 4.5
    loss = simulate(scenario="hover", failures=["2@0.5:prop-loss"], duration=0.8, damping=0.0019)
    assert_allclose(loss.duty_applied, loss.duty_command, rtol=0, atol=0)  # the ESC keeps its duty
    u_end = loss.duty_command[-1, 1]
    # the bell approaches u V / K_T with the time constant J_b R / K_T^2 (6.6 ms): after 0.3 s, within a percent
    # of the speed of the (slowly varying) duty
    assert loss.motor_speed[-1, 1] == pytest.approx(u_end * VBAT / KT, rel=0.01)
    assert simulate(scenario="hover", failures=["2@0.5:prop-loss"], duration=0.8, failure_mode="coast").meta["options"][
        "failure_modes"
    ] == ["prop-loss"]


def test_failure_mode_default_applies_to_scenario():
    """``failure_mode`` sets the mode of the scenario's failures; explicit MotorFailure objects keep theirs."""
    r = simulate(scenario="double", duration=1.05, failure_mode="coast")
    assert {f["mode"] for f in r.meta["failures"]} == {"coast"}
    r2 = simulate(scenario="hover", failures=[MotorFailure(2, 1.0)], duration=1.05, failure_mode="coast")
    assert r2.meta["failures"][0]["mode"] == "brake"


def test_vehicle_bell_inertia_and_friction_fields():
    """Optional vehicle fields: bell inertia (<= rotor inertia) and bearing friction (>= 0), validated."""
    text = _minnie_text()
    veh = parse_vehicle(text.replace("[motor]", "[motor]\nfriction = 1e-7"), "t")
    assert veh.motor.friction == 1e-7
    with pytest.raises(InputError, match="bell_inertia"):
        parse_vehicle(text.replace("[rotors]", "[rotors]\nbell_inertia = 1e-5"), "t")
    with pytest.raises(InputError, match="friction"):
        parse_vehicle(text.replace("[motor]", "[motor]\nfriction = -1"), "t")
    # friction enters the rotor law: J w' = M - d w^2 - b w
    plant = Plant(veh)
    x = np.zeros(plant.nx)
    x[6] = 1.0
    x[13:] = 1000.0
    rate = float(plant.f(x, np.zeros(4))[13])
    assert rate == pytest.approx((-(KT * KT / RES) * 1000.0 - D_COEF * 1e6 - 1e-7 * 1000.0) / J, rel=1e-12)


def _minnie_text():
    from importlib import resources

    return (resources.files("relaxhover") / "vehicles" / "minnie.toml").read_text()
