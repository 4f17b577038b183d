"""Summary metrics and the lost criterion on synthetic histories with known answers."""

from types import SimpleNamespace

import numpy as np

from relaxhover.metrics import LossCriteria, summarize


def _hist(t, z=None, x=None, rates=None, axis_z=None, vz=None):
    n = len(t)
    pos = np.zeros((n, 3))
    if x is not None:
        pos[:, 0] = x
    if z is not None:
        pos[:, 2] = z
    vel = np.zeros((n, 3))
    if vz is not None:
        vel[:, 2] = vz
    om = np.zeros((n, 3)) if rates is None else rates
    axis = np.tile([0.0, 0.0, -1.0], (n, 1))
    if axis_z is not None:
        axis[:, 2] = axis_z
        axis[:, 0] = np.sqrt(1 - axis_z**2)
    return SimpleNamespace(
        t=t, position_ned=pos, velocity_ned=vel, omega_body=om, thrust_axis_ned=axis, wls_converged=np.ones(n)
    )


def test_altitude_horizontal_spin_and_gyro():
    """Altitude loss, horizontal deviation, spin rate and gyro saturation on a synthetic history."""
    t = np.arange(0, 5.0001, 0.0025)
    z = 2.0 * np.sin(np.pi * t / 5)  # down by up to 2 m at t = 2.5 s, back to 0 at the end
    rates = np.zeros((len(t), 3))
    rates[:, 2] = -np.where(t > 1.0, 30.0, 0.0)  # 1719 deg/s, inside the gyro range
    rates[:, 0] = np.where(t > 3.0, 3.0, 0.0)
    rates[np.argmin(np.abs(t - 2.0)), 1] = np.deg2rad(2100.0)  # one sample beyond a 2000 deg/s gyro
    s = summarize(_hist(t, z=z, x=3.0 * t / 5, rates=rates))
    np.testing.assert_allclose(s["max_altitude_loss"], 2.0, rtol=1e-6)  # sampled sine peak at a grid point
    np.testing.assert_allclose(s["final_altitude_offset"], 0.0, atol=1e-12)
    np.testing.assert_allclose(s["max_horizontal_deviation"], 3.0, rtol=1e-12)
    np.testing.assert_allclose(s["max_abs_rates"], [3.0, np.deg2rad(2100.0), 30.0])
    np.testing.assert_allclose(s["first_gyro_saturation_time"], 2.0, atol=1e-9)
    np.testing.assert_allclose(s["gyro_saturated_time"], 0.0025, rtol=1e-9)  # one sample of Ts
    np.testing.assert_allclose(s["steady_spin_rate"], np.hypot(30.0, 3.0), rtol=1e-12)  # last second: |(3, 0, -30)|
    assert not s["lost"] and s["lost_reason"] is None
    assert summarize(_hist(t, rates=rates), gyro_range_deg_s=2200.0)["first_gyro_saturation_time"] is None


def test_lost_reasons():
    """Each loss criterion (altitude, inverted time, sinking, NaN) gives its own reason."""
    t = np.arange(0, 4.0001, 0.0025)
    assert "altitude loss" in summarize(_hist(t, z=0.5 * 9.81 * t**2))["lost_reason"]
    # thrust axis below the horizon for 0.6 s (> 0.5 s) but no altitude loss
    axis_z = np.where((t > 1.0) & (t < 1.6), 0.5, -1.0)
    s = summarize(_hist(t, axis_z=axis_z))
    assert s["lost"] and "below the horizon" in s["lost_reason"]
    # 0.3 s inverted is tolerated by default, not with a 0.2 s limit
    axis_z = np.where((t > 1.0) & (t < 1.3), 0.5, -1.0)
    assert not summarize(_hist(t, axis_z=axis_z))["lost"]
    assert summarize(_hist(t, axis_z=axis_z), criteria=LossCriteria(inverted_time_s=0.2))["lost"]
    # sinking at 2 m/s at the end but only 4 m lost
    s = summarize(_hist(t, z=np.where(t > 2, 2.0 * (t - 2), 0.0), vz=np.where(t > 2, 2.0, 0.0)))
    assert s["lost"] and "sinking" in s["lost_reason"]
    # NaN from some instant: lost, metrics over the finite part
    h = _hist(t, z=0.1 * t)
    h.position_ned[800:, :] = np.nan
    s = summarize(h)
    assert s["lost"] and s["lost_reason"].startswith("non-finite state from t = 2.0000")
    np.testing.assert_allclose(s["max_altitude_loss"], 0.1 * t[799])
