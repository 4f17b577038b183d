"""Tests of ocp.interval: the two ways of building the interval derivatives agree (oracle)."""

import casadi as ca
import numpy as np
import pytest

from ocp.interval import FLAT_MAX_SUBSTEPS, interval_functions
from relaxhover.plant import Plant
from relaxhover.vehicle import load_vehicle


def test_substep_chain_rule_equals_the_flat_derivatives_of_the_quadrotor_interval():
    """Jacobian and Hessian by the chain rule through 4 RK4 sub-steps = CasADi's AD of the flat interval.

    The quadrotor plant (17 states, 4 duties) at random states, duties and multipliers, with a random
    state scaling. Tolerance 1e-12 relative to the largest entry: the two differ by the order of the
    floating-point operations only.
    """
    plant = Plant(load_vehicle("minnie"))
    rng = np.random.default_rng(5)
    sc = rng.uniform(0.5, 2.0, plant.nx)
    flat = interval_functions(plant.f, sc, 4, method="flat")
    sub = interval_functions(plant.f, sc, 4, method="substep")
    for _ in range(3):
        xs = rng.normal(size=plant.nx) * 0.3
        u, h, lam = rng.uniform(size=plant.n_rotors), 0.02, rng.normal(size=plant.nx)
        np.testing.assert_array_equal(np.array(flat[0](xs, u, h)), np.array(sub[0](xs, u, h)))
        for a, b in zip(sub[1](xs, u, h, 0), flat[1](xs, u, h, 0), strict=True):
            a, b = np.array(ca.densify(a)), np.array(ca.densify(b))
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.max(np.abs(b)))
        a, b = (np.array(ca.densify(f[2](xs, u, h, lam))) for f in (sub, flat))
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.max(np.abs(b)))


@pytest.mark.parametrize("substeps", [1, FLAT_MAX_SUBSTEPS, FLAT_MAX_SUBSTEPS + 1, 8])
def test_default_method_follows_the_substep_count(substeps):
    """Flat SX derivatives up to FLAT_MAX_SUBSTEPS sub-steps, the sub-step chain rule (MX) above."""
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    ode = ca.Function("ode", [x, u], [ca.vertcat(x[1], ca.sin(x[0]) * u)])
    _, jac, hes = interval_functions(ode, np.ones(2), substeps)
    expected = "SXFunction" if substeps <= FLAT_MAX_SUBSTEPS else "MXFunction"
    assert jac.class_name() == expected and hes.class_name() == expected


def test_unknown_method_is_refused():
    """A method other than flat or substep raises."""
    x, u = ca.SX.sym("x", 1), ca.SX.sym("u", 1)
    with pytest.raises(ValueError, match="flat"):
        interval_functions(ca.Function("ode", [x, u], [u]), np.ones(1), 2, method="rk45")
