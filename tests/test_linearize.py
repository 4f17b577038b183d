"""Tests of relaxhover.linearize: reduced body-frame linearisation about relaxed hovers."""

import dataclasses

import numpy as np
import pytest

from relaxhover.equilibrium import solve_equilibrium
from relaxhover.errors import InputError
from relaxhover.frames import quat_from_dcm_np
from relaxhover.linearize import (
    Linearization,
    linearize,
    naive_up_vector_jacobian,
    reduced_attitude_model,
    tangent_basis,
)
from relaxhover.plant import Plant, gyro_factor, steady_duty

CASES = [((2, 4), "physical"), ((2, 4), "paper"), ((2, 3, 4), "physical"), ((2, 3, 4), "paper")]


@pytest.fixture(scope="module")
def equilibria(minnie):
    """Return the equilibria of the tested failure cases."""
    out = {}
    for failed, gs in CASES:
        eq = solve_equilibrium(minnie, failed=failed, gyro_sign=gs)
        assert eq.exists
        out[failed, gs] = eq
    return out


def _rot_between(a, b):
    """Minimal rotation matrix R with R a = b (unit vectors)."""
    v = np.cross(a, b)
    c = float(a @ b)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k / (1 + c)


def _up_rate(q, q_dot):
    """d/dt of n_b = M_bg(q) [0, 0, -1] for unit q: Jacobian of the quadratic DCM column (exact)."""
    q0, q1, q2, q3 = q
    jac = -2 * np.array([[-q2, q3, -q0, q1], [q1, q0, q3, q2], [q0, -q1, -q2, q3]])
    return jac @ q_dot


def _oracle(vehicle, eq, gyro_sign):
    """Reduced derivative G(x_red, u_work) evaluated through the FULL plant ``Plant.f`` (tangent chart).

    A reduced state is lifted to a full plant state: attitude M_bg = R(n0 -> n) M_bg0 with
    M_bg0 from ``eq.plant_state()``, velocity V_b0 + alpha n with alpha fixing v_down, and the full
    derivative (quaternion kinematics, V_dot) is mapped back. Independent of the CasADi reduction.
    """
    plant = Plant(vehicle, gyro_sign=gyro_sign, damping=eq.damping)
    lay = plant.layout
    n = vehicle.n_rotors
    work = [i for i in range(n) if i + 1 not in eq.failed]
    x_ref = eq.plant_state()
    from relaxhover.frames import dcm_from_quat_np

    m0 = dcm_from_quat_np(x_ref[lay.quaternion_bg])
    n0 = eq.thrust_axis_body
    np.testing.assert_allclose(m0 @ [0, 0, -1], n0, atol=1e-12)
    tb = tangent_basis(n0)

    def g(xr, uw):
        om, xi, w, vd = xr[0:3], xr[3:5], xr[5 : 5 + n], xr[5 + n]
        nb = n0 + tb @ xi
        nb = nb / np.linalg.norm(nb)
        m_bg = _rot_between(n0, nb) @ m0
        v = eq.velocity_body + (-vd - nb @ eq.velocity_body) * nb
        x = np.zeros(lay.nx)
        x[lay.velocity_body] = v
        x[lay.omega_body] = om
        x[lay.quaternion_bg] = quat_from_dcm_np(m_bg)
        x[lay.rotor_speed] = w
        u = np.zeros(n)
        u[work] = uw
        xd = np.array(plant.f(x, u)).ravel()
        q = x[lay.quaternion_bg]
        n_dot = _up_rate(q, xd[lay.quaternion_bg])
        s = n0 @ nb
        xi_dot = (tb.T @ n_dot * s - tb.T @ nb * (n0 @ n_dot)) / s**2
        vd_dot = -n_dot @ v - nb @ xd[lay.velocity_body]
        return np.concatenate([xd[lay.omega_body], xi_dot, xd[lay.rotor_speed], [vd_dot]])

    return g, work


@pytest.mark.parametrize("failed,gyro_sign", CASES)
def test_jacobian_matches_finite_differences_of_the_full_plant(minnie, equilibria, failed, gyro_sign):
    """A and B equal central finite differences of the full plant (oracle)."""
    eq = equilibria[failed, gyro_sign]
    lin = linearize(minnie, eq)
    g, work = _oracle(minnie, eq, gyro_sign)
    x0, u0 = lin.x0, lin.u0
    # the expansion point is an equilibrium of the full plant too
    assert np.max(np.abs(g(x0, u0))) < 1e-6
    a_fd = np.zeros_like(lin.A)
    for j in range(x0.size):
        h = 1e-6 * max(1.0, abs(x0[j]))
        e = np.zeros(x0.size)
        e[j] = h
        a_fd[:, j] = (g(x0 + e, u0) - g(x0 - e, u0)) / (2 * h)
    b_fd = np.zeros_like(lin.B)
    for j in range(u0.size):
        e = np.zeros(u0.size)
        e[j] = 1e-7
        b_fd[:, j] = (g(x0, u0 + e) - g(x0, u0 - e)) / 2e-7
    # central differences: truncation O(h^2) ~ 1e-12 relative, rounding ~ eps*|terms|/h with motor-law terms
    # of ~1e5 rad/s^2 -> ~1e-5 absolute; 1e-6 relative to each matrix's largest entry covers both
    np.testing.assert_allclose(a_fd, lin.A, rtol=1e-6, atol=1e-6 * np.max(np.abs(lin.A)))
    np.testing.assert_allclose(b_fd, lin.B, rtol=1e-6, atol=1e-6 * np.max(np.abs(lin.B)))
    # the largest relative FD error of A as one number: an order of magnitude inside the tolerance above
    err = np.max(np.abs(a_fd - lin.A)) / np.max(np.abs(lin.A))
    assert err < 1e-7


@pytest.mark.parametrize("failed,gyro_sign", CASES)
def test_eigenvalue_structure_and_no_spurious_zero(minnie, equilibria, failed, gyro_sign):
    """One zero eigenvalue (v_down), the tilt pair +-j|Omega_0|, back-EMF poles of failed rotors; no spurious zero."""
    eq = equilibria[failed, gyro_sign]
    lin = linearize(minnie, eq)
    ev = lin.eigenvalues
    scale = np.max(np.abs(ev))
    # exactly one zero eigenvalue: v_down (no drag); the unit-norm direction adds none
    assert np.sum(np.abs(ev) < 1e-9 * scale) == 1
    # the tilt pair is +-j |Omega_0| (block-triangular structure, see module docstring)
    for s in (1j * eq.spin_rate, -1j * eq.spin_rate):
        assert np.min(np.abs(ev - s)) < 1e-9 * scale
    # the naive 3-vector Jacobian has the spurious zero in addition
    naive = np.linalg.eigvals(naive_up_vector_jacobian(eq.omega_body))
    assert np.min(np.abs(naive)) < 1e-12 * eq.spin_rate
    # failed rotors: back-EMF braking only, -K_T^2/(R J)
    m = minnie.motor
    wf = -(m.torque_constant**2) / (m.resistance * minnie.rotors.inertia[0])
    assert np.sum(np.abs(ev - wf) < 1e-6 * abs(wf)) == len(failed)
    assert lin.controllable_attitude and lin.attitude_uncontrollable.size == 0
    assert lin.input_names == [f"u{i}" for i in range(1, 5) if i not in failed]
    assert lin.residual < 1e-9


@pytest.mark.parametrize("failed,gyro_sign", CASES)
def test_cross_check_with_the_reduced_attitude_model(minnie, equilibria, failed, gyro_sign):
    """The rate/tilt block agrees with the separately derived reduced attitude model."""
    eq = equilibria[failed, gyro_sign]
    lin = linearize(minnie, eq, chart="xy")
    red = reduced_attitude_model(minnie, eq)
    i = lin.index("p", "q", "n_x", "n_y")
    # closed-form derivation vs CasADi AD: same quantities, round-off only
    np.testing.assert_allclose(lin.A[np.ix_(i, i)], red.A, rtol=1e-10, atol=1e-12 * np.max(np.abs(red.A)))
    work = [k for k in range(4) if k + 1 not in failed]
    wi = lin.index(*[f"w_rotor{k + 1}" for k in work])
    dw_dt = 1 / (2 * minnie.rotors.thrust_coefficient[work] * eq.rotor_speed[work])
    np.testing.assert_allclose(
        lin.A[np.ix_(i[:2], wi)] * dw_dt, red.B[:2], rtol=1e-10, atol=1e-12 * np.max(np.abs(red.B))
    )
    # and the two charts are similar matrices
    ev_t, ev_x = linearize(minnie, eq).eigenvalues, lin.eigenvalues
    dist = np.abs(ev_t[:, None] - ev_x[None, :])
    assert np.max(np.min(dist, axis=1)) < 1e-8 * np.max(np.abs(ev_x))
    assert np.max(np.min(dist, axis=0)) < 1e-8 * np.max(np.abs(ev_x))


def _symmetric(minnie):
    """Minnie with the inertia made diagonal (I_xz = I_yz = 0) for the hand-derived case."""
    return dataclasses.replace(minnie, inertia=np.diag(np.diag(minnie.inertia)))


@pytest.mark.parametrize("gyro_sign", ["physical", "paper"])
def test_two_opposing_rotors_structure_by_hand(minnie, gyro_sign):
    """Two opposing rotors: the structure derived by hand (steady yaw rate r = -(d/k) m g / Gamma_z)."""
    veh = _symmetric(minnie)
    r_, mot = veh.rotors, veh.motor
    k, d, jr = r_.thrust_coefficient[0], r_.drag_coefficient[0], r_.inertia[0]
    m, g = veh.mass, veh.gravity
    ix, iy, iz = np.diag(veh.inertia)
    gx, gy, gz = veh.rotational_damping
    sigma = gyro_factor(gyro_sign)
    # Rotors 1 and 3 (spin +1, opposite through the CG) share the weight; upright, spinning about z:
    # T = m g / 2 each, yaw balance -2 d w^2 - Gamma_z r = 0 -> r = -(d/k) m g / Gamma_z (docs/model.md §M26)
    w = np.sqrt(m * g / (2 * k))
    rbar = -(d / k) * m * g / gz
    eq = dict(
        omega_body=np.array([0.0, 0.0, rbar]),
        thrust_axis_body=np.array([0.0, 0.0, -1.0]),
        rotor_speed=np.array([w, 0.0, w, 0.0]),
        duty=steady_duty(veh, [w, 0.0, w, 0.0]),
        failed=(2, 4),
        gyro_sign=gyro_sign,
        damping=veh.rotational_damping,
    )
    eq["duty"][[1, 3]] = 0.0
    lin = linearize(veh, type("Eq", (), eq)(), chart="xy")
    assert lin.residual < 1e-9
    h = jr * (w + w)  # sum J s_i w_i, s = +1 for rotors 1, 3
    kt2r = mot.torque_constant**2 / mot.resistance
    names = lin.state_names
    a = np.zeros((10, 10))
    ix_ = {nm: names.index(nm) for nm in names}
    p_, q_, r0, nx, ny, vd = (ix_[s] for s in ("p", "q", "r", "n_x", "n_y", "v_down"))
    a[p_, p_], a[q_, q_], a[r0, r0] = -gx / ix, -gy / iy, -gz / iz
    a[p_, q_] = (rbar * (iy - iz) + sigma * h) / ix
    a[q_, p_] = (rbar * (iz - ix) - sigma * h) / iy
    a[nx, q_], a[ny, p_] = 1.0, -1.0  # n x Omega with n = -e_z
    a[nx, ny], a[ny, nx] = rbar, -rbar  # -Omega x n
    for i in range(4):
        wi = ix_[f"w_rotor{i + 1}"]
        w_i = w if i in (0, 2) else 0.0
        a[p_, wi] = -r_.position[i, 1] * 2 * k * w_i / ix
        a[q_, wi] = r_.position[i, 0] * 2 * k * w_i / iy
        a[r0, wi] = r_.spin[i] * kt2r / iz  # drag torque + rotor-acceleration reaction
        a[wi, wi] = -kt2r / jr - 2 * d * w_i / jr
        a[vd, wi] = -2 * k * w_i / m
    b = np.zeros((10, 2))
    for c, i in enumerate((0, 2)):
        b[ix_[f"w_rotor{i + 1}"], c] = mot.torque_constant * mot.battery_voltage / (mot.resistance * jr)
        b[r0, c] = -r_.spin[i] * mot.torque_constant * mot.battery_voltage / (mot.resistance * iz)
    # entries by hand vs AD; rotor-law entries ~4e4 set the round-off scale
    np.testing.assert_allclose(lin.A, a, rtol=1e-10, atol=1e-12 * np.max(np.abs(a)))
    np.testing.assert_allclose(lin.B, b, rtol=1e-10, atol=1e-12 * np.max(np.abs(b)))
    # tangent chart at n = -e_z: t1 = e_x, t2 = -e_y
    np.testing.assert_allclose(tangent_basis([0, 0, -1]), [[1, 0], [0, -1], [0, 0]], atol=1e-15)
    # the solver finds the same equilibrium for this symmetric vehicle
    sol = solve_equilibrium(veh, failed=(2, 4), gyro_sign=gyro_sign)
    np.testing.assert_allclose(sol.omega_body, eq["omega_body"], atol=1e-6 * abs(rbar))
    np.testing.assert_allclose(sol.rotor_speed, eq["rotor_speed"], rtol=1e-8)


def test_hover_linearization_and_npz_roundtrip(minnie, equilibria, tmp_path):
    """The static-hover linearization and the npz round trip."""
    from relaxhover.trim import hover_trim

    tr = hover_trim(minnie)
    eq = type(
        "Eq",
        (),
        dict(
            omega_body=np.zeros(3),
            thrust_axis_body=np.array([0, 0, -1.0]),
            rotor_speed=tr.rotor_speed,
            duty=tr.duty,
            failed=(),
        ),
    )()
    lin = linearize(minnie, eq)
    # static hover: the tilt is a pure double integrator (two zeros) plus v_down
    assert np.sum(np.abs(lin.eigenvalues) < 1e-9) == 3
    assert lin.controllable_attitude
    path = tmp_path / "lin.npz"
    lin2 = linearize(minnie, equilibria[(2, 3, 4), "physical"])
    lin2.to_npz(path)
    back = Linearization.from_npz(path)
    np.testing.assert_array_equal(back.A, lin2.A)
    assert back.state_names == lin2.state_names and back.failed == (2, 3, 4)


def test_rejects_non_equilibrium(minnie, equilibria):
    """A point that is not an equilibrium of the model raises InputError."""
    eq = equilibria[(2, 4), "physical"]
    bad = type(
        "Eq",
        (),
        dict(
            omega_body=eq.omega_body * 1.1,
            thrust_axis_body=eq.thrust_axis_body,
            rotor_speed=eq.rotor_speed,
            duty=eq.duty,
            failed=eq.failed,
        ),
    )()
    with pytest.raises(InputError, match="not an equilibrium"):
        linearize(minnie, bad)
