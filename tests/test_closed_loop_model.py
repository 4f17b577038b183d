"""Tests of analysis.stability.closed_loop_model: the public helpers of the sampled passive closed loop."""

import math

import numpy as np
import pytest

from analysis.stability.closed_loop_model import ClosedLoopModel, yaw_rotation
from relaxhover.trim import hover_trim


@pytest.fixture(scope="module")
def model_and_hover(minnie):
    """Closed-loop model of the triple failure and the healthy hover trim state (controller then plant)."""
    model = ClosedLoopModel(minnie, (2, 3, 4), "paper", 0.0019)
    tr = hover_trim(model.vehicle)
    return model, np.concatenate([model.controller.initial_state(tr.state, tr.duty), tr.state])


def test_yaw_rotation_closed_form():
    # closed form: a rotation by +90 deg about NED down turns north into east; exact up to cos(pi/2) ~ 6e-17
    np.testing.assert_allclose(yaw_rotation(math.pi / 2) @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    a, b = yaw_rotation(0.3), yaw_rotation(-1.1)
    # a one-parameter group of orthogonal matrices: round-off only
    np.testing.assert_allclose(a @ b, yaw_rotation(0.3 - 1.1), atol=1e-15)
    np.testing.assert_allclose(a @ a.T, np.eye(3), atol=1e-15)


def test_step_jacobians_match_the_single_jacobian(model_and_hover):
    model, _ = model_and_hover
    zs = model.simulate(model.from_hover(settle=0.5), 2)  # spinning down after the failures
    js = model.step_jacobians(zs)
    assert js.shape == (len(zs), model.nz, model.nz)
    for zk, jk in zip(zs, js, strict=True):
        # invariant: the mapped call evaluates the same AD expression as the single call (round-off only)
        j, _ = model.jacobian(zk)
        np.testing.assert_allclose(model.clean_jacobian(jk), j, rtol=1e-12, atol=1e-12)


def test_state_scale_bounds_the_samples(model_and_hover):
    model, z = model_and_hover
    zs = np.vstack([z, model.f(z)])
    s = model.state_scale(zs)
    assert s.shape == (model.nz,) and np.all(s > 0)
    assert np.all(s >= np.max(np.abs(zs), axis=0))


def test_is_spinning(model_and_hover):
    model, z = model_and_hover
    assert not model.is_spinning(z)  # the hover does not spin
    spin = z.copy()
    spin[model.nxc + 5] = 10.0  # r = 10 rad/s, upright, at rest: a relaxed hover by the definition
    assert model.is_spinning(spin)
    spin[model.nxc + 5] = np.nan
    assert not model.is_spinning(spin)
