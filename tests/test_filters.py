"""Discrete filters of the controller against their closed-form discrete responses (docs/model.md §M14-§M15)."""

import math

import casadi as ca
import numpy as np
import pytest

from relaxhover.control import ControllerParams
from relaxhover.control.filters import discrete_derivative, pt1_step, pt2_poles, pt2_step, pt2_transition

TS = 0.0025


def _pt2_run(omega, zeta, u_seq, y0=0.0, yd0=0.0):
    """Run pt2_step through mapaccum (one CasADi call) and return y_k, yd_k, ydd_k for k = 0..N-1."""
    x = ca.SX.sym("x", 2)
    u = ca.SX.sym("u")
    ydd, yn, ydn = pt2_step(x[0], x[1], u, omega, zeta, TS)
    f = ca.Function("f", [x, u], [ca.vertcat(yn, ydn), ca.vertcat(x, ydd)])
    n = len(u_seq)
    _, out = f.mapaccum("F", n)(ca.DM([y0, yd0]), ca.DM(u_seq).T)
    out = np.array(out)
    return out[0], out[1], out[2]


def _matrix_power_closed_form(phi, k):
    """Phi^k from the eigen-decomposition (distinct poles) or the Jordan form (double pole)."""
    lam, vec = np.linalg.eig(phi)
    if abs(lam[0] - lam[1]) > 1e-6 * max(1.0, abs(lam[0])):
        return (vec @ np.diag(lam**k) @ np.linalg.inv(vec)).real
    lm = lam.real.mean()
    nil = phi - lm * np.eye(2)  # nilpotent part: (Phi - lambda I)^2 = 0 for the double pole
    return lm**k * np.eye(2) + (k * lm ** (k - 1) if k > 0 else 0.0) * nil


def _closed_form_step(omega, zeta, n, amplitude=1.0):
    phi, b = pt2_transition(omega, zeta, TS)
    inv = np.linalg.inv(np.eye(2) - phi)
    return np.array([(inv @ (np.eye(2) - _matrix_power_closed_form(phi, k)) @ b * amplitude) for k in range(n)])


def test_sensor_filter_double_pole():
    """The forward-Euler sensor PT2 has the double pole 1 - omega Ts (closed form)."""
    p = ControllerParams()
    poles = pt2_poles(p.omega_sens, p.zeta_sens, p.ts)
    # docs/model.md §M15: double pole at 1 - omega Ts = -0.2566 (4 digits quoted); eigvals of a defective 2x2
    # matrix are only accurate to sqrt(machine eps) ~ 1e-8, hence the tolerance
    np.testing.assert_allclose(poles, [1 - p.omega_sens * p.ts] * 2, atol=1e-7)
    assert abs(1 - p.omega_sens * p.ts + 0.2566) < 5e-5
    phi, _ = pt2_transition(p.omega_sens, 1.0, p.ts)
    nil = phi - (1 - p.omega_sens * p.ts) * np.eye(2)
    np.testing.assert_allclose(nil @ nil, 0.0, atol=1e-9)  # Jordan block: the closed form below is exact


@pytest.mark.parametrize(
    ("omega", "zeta"),
    [(80 * 2 * math.pi, 1.0), (15.0, 1.0), (2 / ControllerParams().t_att, 1.0), (15.0, 0.7), (300.0, 1.3)],
)
def test_pt2_step_response_closed_form(omega, zeta):
    """PT2 step response equals the closed-form discrete recursion."""
    n = 200
    y, yd, ydd = _pt2_run(omega, zeta, np.ones(n))
    ref = _closed_form_step(omega, zeta, n)
    # rounding of a stable recursion over 200 steps: a few 1e-15 per step, values O(1) (yd O(omega))
    np.testing.assert_allclose(y, ref[:, 0], atol=1e-12)
    np.testing.assert_allclose(yd, ref[:, 1], atol=1e-12 * omega)
    # y_ddot output depends on the current input (feedthrough): omega^2 (u - y) - 2 zeta omega yd
    np.testing.assert_allclose(ydd, omega**2 * (1 - ref[:, 0]) - 2 * zeta * omega * ref[:, 1], atol=1e-9 * omega**2)
    assert y[0] == 0.0 and y[1] == 0.0  # no feedthrough to y: the step shows up at k = 2


def test_sensor_filter_impulse_alternates():
    """The sensor filter's impulse response alternates in sign (pole at -0.2566)."""
    p = ControllerParams()
    n = 30
    u = np.zeros(n)
    u[0] = 1.0
    y, _, _ = _pt2_run(p.omega_sens, 1.0, u)
    phi, b = pt2_transition(p.omega_sens, 1.0, p.ts)
    ref = np.array([(_matrix_power_closed_form(phi, k - 1) @ b)[0] if k >= 1 else 0.0 for k in range(n)])
    np.testing.assert_allclose(y, ref, atol=1e-13)
    # double pole at -0.2566: the impulse response alternates in sign from k = 3 on
    s = np.sign(y[3:])
    assert np.all(s[1:] == -s[:-1])
    np.testing.assert_allclose(np.sum(y), 1.0, atol=1e-10)  # DC gain 1 (sum of the impulse response)


def test_reference_delay_ramp_lag_is_t_att():
    """The PT2(2/T, zeta=1) delay filters lag a ramp by exactly T (discrete velocity error constant)."""
    p = ControllerParams()
    for t_delay in (p.t_att, p.t_inner):
        n = 2000
        ramp = np.arange(n) * TS
        y, _, _ = _pt2_run(2 / t_delay, 1.0, ramp)
        # steady-state error of the forward-Euler PT2 for a unit-slope ramp: 2 zeta/omega = t_delay
        np.testing.assert_allclose(ramp[-1] - y[-1], t_delay, rtol=1e-9)
    np.testing.assert_allclose(p.t_att, 0.0319789, atol=1e-7)  # docs/model.md §M18 (7 digits quoted)
    np.testing.assert_allclose(p.t_inner, 0.165312, atol=1e-6)  # docs/model.md §M16
    np.testing.assert_allclose(2 / p.t_att, 62.5413, atol=1e-4)
    np.testing.assert_allclose(2 / p.t_inner, 12.0983, atol=1e-4)


def test_pt1_with_rate_limit_closed_form():
    """Velocity-reference PT1 (T = 0.6 s, slope limit 12 m/s^2) on a 10 m/s step: ramp, then geometric."""
    t_const, lim, target, n = 0.6, 12.0, 10.0, 400
    x = ca.SX.sym("x")
    u = ca.SX.sym("u")
    yd, yn = pt1_step(x, u, t_const, TS, -lim, lim)
    f = ca.Function("f", [x, u], [yn, ca.vertcat(x, yd)])
    _, out = f.mapaccum("F", n)(0.0, ca.DM.ones(1, n) * target)
    y = np.array(out)[0]
    # closed form: y_k = lim Ts k while (target - y_k)/T >= lim, afterwards the linear recursion
    k_sat = int(np.floor((target - lim * t_const) / (lim * TS))) + 1  # first k with y_k > target - lim T
    ref = np.empty(n)
    ks = np.arange(n)
    ref[: k_sat + 1] = lim * TS * ks[: k_sat + 1]
    a = 1 - TS / t_const
    ref[k_sat + 1 :] = target - (target - ref[k_sat]) * a ** (ks[k_sat + 1 :] - k_sat)
    np.testing.assert_allclose(y, ref, atol=1e-12)  # rounding over 400 steps of O(10) values
    # the filter's own output leaves the slope limit exactly at the closed-form step, and the run
    # covers both regimes (rate-limited ramp, then the linear recursion)
    rate_limited = np.isclose(np.diff(y), lim * TS, rtol=1e-9, atol=0.0)
    assert 0 < k_sat < n - 1
    assert rate_limited[:k_sat].all() and not rate_limited[k_sat:].any()


def test_discrete_derivative_of_filtered_ramp():
    """Backward difference of a ramp is its slope (closed form)."""
    x = ca.SX.sym("x", 2)
    d = discrete_derivative(x[0], x[1], TS)
    f = ca.Function("d", [x], [d])
    np.testing.assert_allclose(float(f([0.3, 0.3 - 2.0 * TS])), 2.0, rtol=1e-12)
