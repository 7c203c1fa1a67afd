"""The positioning move: exact ends, rest to rest, inside the scaled limits."""
import numpy as np
import pytest

from skillblend_driver import ur5e
from skillblend_driver.minimum_jerk import minimum_jerk_move, profile


def test_move_reaches_goal_at_rest_within_limits():
    q0 = ur5e.HOME
    q1 = ur5e.HOME + np.array([1.0, -0.4, 0.3, 0.2, -0.1, 2.0])
    t, q, qd, qdd = minimum_jerk_move(q0, q1, velocity_scale=0.3, acceleration_scale=0.3)
    np.testing.assert_allclose(q[0], q0)
    np.testing.assert_allclose(q[-1], q1, atol=1e-12)
    np.testing.assert_allclose(qd[[0, -1]], 0.0, atol=1e-12)
    assert np.all(np.abs(qd) <= 0.3 * ur5e.VELOCITY_LIMITS + 1e-9)
    assert np.all(np.abs(qdd) <= 0.3 * ur5e.ACCELERATION_LIMITS + 1e-9)
    # the limiting joint (wrist 3, 2 rad) actually reaches its velocity bound: the timing is tight
    assert np.abs(qd[:, 5]).max() > 0.99 * 0.3 * ur5e.VELOCITY_LIMITS[5]
    # qd is the derivative of q
    np.testing.assert_allclose(np.gradient(q, t, axis=0)[5:-5], qd[5:-5], atol=1e-3)


def test_profile_derivatives_match_finite_differences_and_ends_rest():
    tau = np.linspace(0.0, 1.0, 20001)
    s, ds, dds = profile(tau)
    h = tau[1] - tau[0]
    np.testing.assert_allclose(np.gradient(s, h)[1:-1], ds[1:-1], atol=1e-6)
    np.testing.assert_allclose(np.gradient(ds, h)[1:-1], dds[1:-1], atol=1e-5)
    np.testing.assert_allclose([s[0], s[-1], ds[0], ds[-1], dds[0], dds[-1]], [0, 1, 0, 0, 0, 0], atol=1e-12)
    assert ds.max() == pytest.approx(15.0 / 8.0, rel=1e-6)            # at tau = 1/2
    assert np.abs(dds).max() == pytest.approx(10.0 / np.sqrt(3.0), rel=1e-6)
    np.testing.assert_array_equal(profile([-1.0, 2.0])[0], [0.0, 1.0])   # clipped outside [0, 1]


@pytest.mark.parametrize('distance', [1e-3, 0.01, 0.1, 1.0, 3.0])
def test_short_and_long_moves_stay_inside_the_jerk_limit_too(distance):
    # timed by acceleration alone, a 10 mrad move had a jerk of 375 rad/s^3 (the driver refuses that)
    q1 = ur5e.HOME + distance * np.array([1.0, -0.5, 0.3, 1.0, 0.0, 0.2])
    t, q, qd, qdd = minimum_jerk_move(ur5e.HOME, q1, velocity_scale=0.3, acceleration_scale=0.3, jerk_scale=0.3)
    jerk = np.diff(qdd, axis=0) / np.diff(t)[:, None]
    assert np.abs(jerk).max() <= 0.3 * ur5e.JERK_LIMITS.max() * (1 + 1e-3)
    assert np.abs(qdd).max() <= 0.3 * ur5e.ACCELERATION_LIMITS.max() + 1e-9
    np.testing.assert_allclose(q[-1], q1, atol=1e-12)
