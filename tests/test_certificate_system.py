"""The polynomial rates subsystem of the certificates: plant oracle, equilibrium, invariant domain, start states."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from analysis.certificate.polynomial import Polynomial, monomials
from analysis.certificate.system import invariant_domain, rate_system, start_state, third_motor
from relaxhover.errors import InputError
from relaxhover.failures import FAILURE_MODES
from relaxhover.plant import Plant
from relaxhover.vehicle import load_vehicle


def test_polynomial_algebra_and_json_roundtrip():
    """Products, derivatives, substitution and the file encoding against direct evaluation."""
    rng = np.random.default_rng(1)
    p = Polynomial(3, {e: rng.normal() for e in monomials(3, 3)})
    q = Polynomial(3, {e: rng.normal() for e in monomials(3, 2)})
    y = rng.normal(size=(50, 3))
    assert_allclose((p * q)(y), p(y) * q(y), rtol=1e-12, atol=1e-12)
    assert_allclose((p - 2 * q + 1)(y), p(y) - 2 * q(y) + 1, rtol=1e-12, atol=1e-12)
    h = 1e-6
    e0 = np.array([h, 0, 0])
    assert_allclose(p.diff(0)(y), (p(y + e0) - p(y - e0)) / (2 * h), rtol=1e-6, atol=1e-6)
    f = np.array([2.0, 0.5, -3.0])
    assert_allclose(p.scale_variables(f)(y), p(y * f), rtol=1e-12, atol=1e-12)
    back = Polynomial.from_json(p.to_json(), 3)
    assert back.terms == p.terms


@pytest.mark.parametrize("mode", FAILURE_MODES)
@pytest.mark.parametrize("sign", ["physical", "paper"])
def test_rate_system_matches_the_plant(mode, sign):
    """F + u G in SI equals the plant's body-rate and rotor equations (oracle: the CasADi Plant)."""
    sysm = rate_system("minnie", damping=0.0019, gyro_sign=sign, failure_mode=mode)
    plant = Plant(
        load_vehicle("minnie").with_damping(0.0019), gyro_sign=sign, failed_modes=dict.fromkeys((2, 3, 4), mode)
    )
    rng = np.random.default_rng(7)
    for _ in range(5):
        x = np.concatenate([rng.normal(scale=40, size=3), rng.uniform(0, 2500, size=4)])
        u = rng.uniform()
        xp = np.zeros(plant.nx)
        xp[6] = 1.0
        xp[3:6], xp[13:] = x[:3], x[3:]
        ref = np.array(plant.f(xp, np.array([u, 0, 0, 0]))).ravel()
        got = sysm.rhs(x[None], u)[0]
        # the same double-precision expressions, regrouped as a polynomial: agreement to rounding
        assert_allclose(got[:3], ref[3:6], rtol=1e-10, atol=1e-9)
        assert_allclose(got[3:], ref[13:], rtol=1e-10, atol=1e-6)


def test_relaxed_hover_is_an_equilibrium_of_the_polynomial_system():
    """At the target centre and u*, every derivative vanishes (the equilibrium solver's residual scale)."""
    sysm = rate_system("minnie", damping=0.0019)
    xdot = sysm.rhs(sysm.target_center[None], sysm.u_star)[0]
    assert_allclose(xdot, 0.0, atol=1e-7)
    assert sysm.working == 1 and sysm.target_states == (0, 1, 2, 3)
    assert_allclose(sysm.scale[:3], np.linalg.norm(sysm.omega_star))


def test_invariant_domain_energy_decreases_on_its_boundary():
    """On the ellipsoid's boundary the rotational energy decreases for both end duties (sampled invariant)."""
    sysm = rate_system("minnie", damping=0.0019)
    st = start_state(sysm)
    dom = invariant_domain(sysm, st)
    g = dom.polynomials[0]
    assert g(st.x / sysm.scale) > 0
    inertia = np.asarray(sysm.vehicle.inertia)
    rng = np.random.default_rng(3)
    d = rng.normal(size=(2000, 3))
    # points on g = 0: scale each direction to the boundary of the ellipsoid
    quad = np.einsum("ni,ij,nj->n", d, inertia, d)
    e2 = 1.0 / (-(g - 1).terms[(2, 0, 0, 0, 0, 0, 0)] / (inertia[0, 0] * sysm.scale[0] ** 2))
    om = d * np.sqrt(e2 / quad)[:, None]
    w = rng.uniform(0, 1, size=(2000, 4)) * dom.box[3:, 1]
    x = np.concatenate([om, w], axis=1)
    assert_allclose(g(x / sysm.scale), 0.0, atol=1e-9)
    for u in (sysm.duty_min, sysm.duty_max):
        xdot = sysm.rhs(x, u)
        e_dot = np.einsum("ni,ij,nj->n", om, inertia, xdot[:, :3])
        assert np.all(e_dot < 0)


def test_start_states():
    """Hover: the trim; a delay: the passive run at the third failure (motor 3 after 2 and 4)."""
    sysm = rate_system("minnie", damping=0.0019)
    assert third_motor(sysm) == 3
    hover = start_state(sysm)
    assert_allclose(hover.x[:3], 0.0)
    assert_allclose(hover.x[3:], 997.4377551940, rtol=1e-9)
    from relaxhover.simulate import simulate

    st = start_state(sysm, delay=0.5)
    ref = simulate("minnie", scenario="hover", failures=["2@1", "4@1", "3@1.5"], duration=1.6, damping=0.0019)
    k = int(np.argmin(np.abs(ref.t - 1.5)))
    assert_allclose(st.x, np.concatenate([ref.omega_body[k], ref.motor_speed[k]]), rtol=0, atol=0)
    rh = start_state(sysm, from_failed=(2, 4))
    assert rh.x[4] == 0.0 and rh.x[6] == 0.0 and rh.x[2] < -10
    with pytest.raises(InputError, match="at most one"):
        start_state(sysm, delay=0.5, from_failed=(2, 4))
    with pytest.raises(InputError, match="exactly one working rotor"):
        rate_system("minnie", failed=(2, 4))
