"""The barrier search: momentum coordinates, invariant ball and funnel, separator LP, witnesses, search verdicts."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from analysis.certificate.momentum import (
    ball_radius,
    box_polynomials,
    funnel_margin,
    funnel_polynomial,
    momentum_coordinates,
)
from analysis.certificate.polynomial import Polynomial
from analysis.certificate.samples import separator, witness_search
from analysis.certificate.sosprog import Basis
from analysis.certificate.system import rate_system, start_state
from relaxhover.failures import FAILURE_MODES

pytest.importorskip("cvxpy")


def _tops(sysm):
    return np.array([2 * sysm.target_center[3 + i] if i + 1 == sysm.working else 1500.0 for i in range(sysm.n - 3)])


@pytest.mark.parametrize("mode", FAILURE_MODES)
@pytest.mark.parametrize("sign", ["physical", "paper"])
def test_momentum_field_is_the_affine_image_of_the_rates_field(mode, sign):
    """z_dot = A (F(y) + u G(y)) at random points, and the duty enters only the working rotor's row."""
    sysm = rate_system("minnie", damping=0.0019, gyro_sign=sign, failure_mode=mode)
    coords = momentum_coordinates(sysm, 0.8, _tops(sysm))
    rng = np.random.default_rng(3)
    y = np.concatenate([rng.normal(size=(20, 3)), rng.uniform(0, 1.5, size=(20, sysm.n - 3))], axis=1)
    z = coords.to_z(y)
    assert_allclose(coords.to_y(z), y, rtol=1e-12, atol=1e-12)
    for u in (sysm.duty_min, 0.5, sysm.duty_max):
        ydot = sysm.rhs(y * sysm.scale, u) / sysm.scale
        want = ydot @ coords.matrix.T
        got = np.stack([p(z) for p in coords.field(u)], axis=1)
        # an exact affine substitution, regrouped: agreement to the rounding of the coefficients
        assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.max(np.abs(want)))
    for i, g in enumerate(coords.input):
        if i != 3:
            assert not g.terms, f"the duty enters row {coords.names[i]}"


def test_smallest_momentum_ball_is_invariant_and_tight():
    """With the failed rotors at rest, d|l|^2/dt <= 0 on the sphere of the computed radius, > 0 somewhere inside.

    Oracle: 200 000 random directions and working-rotor speeds, independent of the Fibonacci grid.
    """
    sysm = rate_system("minnie", damping=0.0019)
    unit = momentum_coordinates(sysm, 1.0, _tops(sysm))
    radius = ball_radius(unit)
    assert np.isfinite(radius) and radius > 0
    rng = np.random.default_rng(11)
    d = rng.normal(size=(200_000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    v = rng.uniform(-1, 1, size=(200_000, 1))

    def radial(r):
        z = np.concatenate([r * d, v, np.zeros((len(d), unit.n - 4))], axis=1)
        return sum(d[:, k] * unit.drift[k](z) for k in range(3))

    # the refined maximum of a smooth ratio: the sampled oracle cannot exceed it by more than rounding
    assert np.max(radial(radius * (1 + 1e-6))) <= 0
    assert np.max(radial(0.95 * radius)) > 0


def test_funnel_face_margin_is_positive_and_a_lower_bound_on_the_sampled_face():
    """The SOS margin of the funnel face is positive for the gain the search uses and bounds g_dot there."""
    sysm = rate_system("minnie", damping=0.0019)
    unit = momentum_coordinates(sysm, 1.0, _tops(sysm))
    coords = momentum_coordinates(sysm, 1.05 * ball_radius(unit), _tops(sysm))
    duties = (sysm.duty_min, sysm.duty_max)
    good = funnel_margin(coords, funnel_polynomial(coords, 0.3), duties)
    assert good > 0
    # oracle of the SOS bound: sample the face g = 0 inside the rotor box, g_dot >= margin there
    g = funnel_polynomial(coords, 0.3)
    rng = np.random.default_rng(5)
    s = rng.uniform(0, 1, size=(5000, coords.n - 4))
    rest = 1 - 0.3 * s.sum(axis=1)
    keep = rest > 0
    d = rng.normal(size=(5000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    z = np.concatenate([d * np.sqrt(np.clip(rest, 0, None))[:, None], rng.uniform(-1, 1, (5000, 1)), s], axis=1)[keep]
    assert_allclose(g(z), 0.0, atol=1e-12)
    for u in duties:
        gdot = g.lie_derivative(coords.field(u))(z)
        assert np.min(gdot) >= good - 1e-9
    assert len(box_polynomials(coords)) == 1 + coords.n - 4


def test_separator_lp_separates_disjoint_sets_and_reports_overlap():
    """Two concentric shells are separated by a quadratic (violation 0); overlapping clouds are not."""
    rng = np.random.default_rng(2)
    d = rng.normal(size=(400, 2))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    inner = d[:200] * rng.uniform(0, 0.5, (200, 1))
    outer = d[200:] * rng.uniform(1.0, 2.0, (200, 1))
    c, viol = separator(inner, outer, Basis(2, 2), rng)
    assert viol <= 1e-9
    p = Basis(2, 2).evaluate(inner) @ c
    q = Basis(2, 2).evaluate(outer) @ c
    assert np.max(p) <= -1 + 1e-7 and np.min(q) >= 1 - 1e-7
    _, viol = separator(inner, np.concatenate([outer, inner[:3]]), Basis(2, 2), rng)
    assert viol >= 1 - 1e-9  # a point in both sets: p <= -1 and p >= 1 cannot both hold


def test_witness_found_for_the_paper_sign_from_hover():
    """Paper sign from hover: sampled duty sequences reach the relaxed hover's rates (a known recovery)."""
    sysm = rate_system("minnie", damping=0.0019, gyro_sign="paper")
    start = start_state(sysm)
    wit = witness_search(sysm, start.x, np.random.default_rng(0), count=200, rounds=2, horizon=6.0)
    assert wit.found and wit.distance <= sysm.target_radius


def test_witness_search_is_deterministic():
    """The same seed gives the same sequences, distances and samples (counts, not time, bound the search)."""
    sysm = rate_system("minnie", damping=0.0019)
    start = start_state(sysm, delay=0.5)
    runs = [witness_search(sysm, start.x, np.random.default_rng(4), count=40, rounds=2, horizon=1.0) for _ in "ab"]
    assert runs[0].distance == runs[1].distance and runs[0].time == runs[1].time
    np.testing.assert_array_equal(runs[0].states, runs[1].states)


def test_target_polynomial_is_positive_exactly_inside_the_target_ball():
    """The target polynomial used by the search is rho^2 - |y_T - y_c|^2."""
    from analysis.certificate.sos import target_polynomial

    sysm = rate_system("minnie", damping=0.0019)
    t = target_polynomial(sysm)
    yc = sysm.target_center / sysm.scale
    e = np.zeros(sysm.n)
    e[0] = 1.0
    assert_allclose(t(yc[None]), sysm.target_radius**2)
    assert_allclose(t((yc + sysm.target_radius * e)[None]), 0.0, atol=1e-12)
    assert isinstance(t, Polynomial)


@pytest.mark.parametrize("mode", FAILURE_MODES)
def test_tubes_pair_identical_failed_rotors_and_are_invariant_on_their_faces(mode):
    """From hover all failed rotors spin down alike: tubes (2,3), (3,4); on each face the tube grows (sampled)."""
    from analysis.certificate.momentum import tube_polynomials

    sysm = rate_system("minnie", damping=0.0019, failure_mode=mode)
    start = start_state(sysm)
    tops = np.array([2 * sysm.target_center[3]] + [1.01 * start.x[3 + i] for i in range(1, sysm.n - 3)])
    coords = momentum_coordinates(sysm, 0.8, tops)
    z0 = coords.to_z(start.x / sysm.scale)[0]
    tubes, pairs = tube_polynomials(coords, z0, 0.05)
    assert pairs == [(2, 3), (3, 4)]
    rng = np.random.default_rng(9)
    z = np.concatenate([rng.normal(scale=0.5, size=(4000, 4)), rng.uniform(0, 1, size=(4000, coords.n - 4))], axis=1)
    for t, (a, b) in zip(tubes, pairs, strict=True):
        i, k = 4 + sysm.failed.index(a), 4 + sysm.failed.index(b)
        face = z.copy()
        face[:, k] = np.clip(face[:, i] + rng.choice([-0.05, 0.05], size=len(z)), 0, 1)
        face = face[np.abs(np.abs(face[:, i] - face[:, k]) - 0.05) < 1e-12]
        assert_allclose(t(face), 0.0, atol=1e-12)
        for u in (sysm.duty_min, sysm.duty_max):
            assert np.min(t.lie_derivative(coords.field(u))(face)) > 0
    # unequal start speeds: no tube
    x0 = start.x.copy()
    x0[5] *= 0.9
    z1 = coords.to_z(x0 / sysm.scale)[0]
    assert tube_polynomials(coords, z1, 0.05)[1] == [(2, 4)]
