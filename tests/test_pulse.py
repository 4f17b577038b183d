"""Pulse search of spin-up profiles (ocp.pulse): consistency with the OCP's integrator, reproducibility."""

import numpy as np
import pytest

from ocp.nlp import OcpNlp
from ocp.problem import make_problem
from ocp.pulse import pulse_candidates, sample_on_grid
from relaxhover.vehicle import load_vehicle


@pytest.fixture(scope="module")
def paper_problem():
    return make_problem(
        load_vehicle("minnie"), failed=(2, 3, 4), horizon=6.0, gyro_sign="paper", intervals_per_rev=8, substeps=8
    )


def test_candidates_reach_relaxed_hover_rates_on_the_ocp_grid(paper_problem):
    """Every kept profile, rolled out by the transcription's own integrator, ends at the relaxed-hover rates.

    The rollout here is an independent path (OcpNlp.rollout: the compiled interval map of the NLP, scaled
    states) against the search's mapped plant RK4 step; both are RK4 with the same step, so the final rates
    agree to rounding (1e-6 rad/s after a 6 s tumble) and each is within the 2 rad/s acceptance.
    """
    pb = paper_problem
    cands = pulse_candidates(pb, samples=2000, seed=0)
    assert cands, "paper sign, minnie: the search finds spin-up profiles from hover"
    errs = [c.rate_error for c in cands]
    assert errs == sorted(errs) and errs[-1] <= 2.0
    nlp = OcpNlp(pb)
    for c in cands[:3]:
        u = sample_on_grid(c, pb, pb.vehicle.n_rotors)
        np.testing.assert_array_equal(u[1:], 0.0)  # failed rotors get duty 0
        assert u[0].min() >= 0.0 and u[0].max() <= 1.0
        x = nlp.rollout(u)
        om = x[pb.plant.layout.omega_body, -1]
        err = float(np.linalg.norm(om - pb.equilibrium.omega_body))
        np.testing.assert_allclose(err, c.rate_error, atol=1e-6)
        # the profile ends at the relaxed-hover duty of the remaining rotor
        np.testing.assert_allclose(u[0, -1], pb.equilibrium.duty[0], rtol=0, atol=1e-12)


def test_search_is_reproducible_and_the_seed_matters(paper_problem):
    """The same seed gives the same candidates bit for bit; another seed draws other profiles."""
    a = pulse_candidates(paper_problem, samples=500, seed=7)
    b = pulse_candidates(paper_problem, samples=500, seed=7)
    assert [c.rate_error for c in a] == [c.rate_error for c in b]
    for ca_, cb in zip(a, b, strict=True):
        np.testing.assert_array_equal(ca_.duty, cb.duty)
    other = pulse_candidates(paper_problem, samples=500, seed=8)
    assert [c.rate_error for c in other] != [c.rate_error for c in a]


def test_hover_with_constant_relaxed_hover_duty_is_not_a_candidate(paper_problem):
    """The naive profile (relaxed-hover duty from t = 0) tumbles: far from the relaxed-hover rates."""
    pb = paper_problem
    nlp = OcpNlp(pb)
    u = np.zeros((4, pb.intervals))
    u[0] = pb.equilibrium.duty[0]
    x = nlp.rollout(u)
    assert np.linalg.norm(x[pb.plant.layout.omega_body, -1] - pb.equilibrium.omega_body) > 50.0
