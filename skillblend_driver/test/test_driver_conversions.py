"""msg <-> ndarray conversions: exact round trips, including times that round up to a whole second."""
import numpy as np
import pytest

from skillblend_driver import conversions, ur5e


@pytest.mark.parametrize('t', [0.0, 0.002, 1.5, 5.9999999999, 5.99999999951, 2.0 - 1e-12, 1234.000000001])
def test_duration_round_trip(t):
    d = conversions.seconds_to_duration(t)
    assert 0 <= d.nanosec < 1_000_000_000
    assert conversions.duration_to_seconds(d) == pytest.approx(t, abs=1e-9)


def test_uniform_time_stays_strictly_increasing():
    # 0.002 s steps accumulate float error (e.g. 5.9999999999); the message times must still increase
    t = np.arange(20000) * 0.002
    q = np.tile(ur5e.HOME, (len(t), 1))
    back, q2, qd, qdd = conversions.joint_trajectory_to_arrays(conversions.arrays_to_joint_trajectory(t, q))
    assert np.all(np.diff(back) > 0)
    np.testing.assert_allclose(back, t, atol=1e-9)
    np.testing.assert_array_equal(q2, q)
    assert qd is None and qdd is None


def test_pose_wrench_twist_round_trips():
    p, quat = np.array([0.1, -0.2, 0.3]), np.array([0.0, 0.0, np.sin(0.3), np.cos(0.3)])
    p2, q2 = conversions.pose_to_arrays(conversions.arrays_to_pose(p, quat))
    np.testing.assert_allclose(p2, p)
    np.testing.assert_allclose(q2, quat)
    w = np.arange(6.0)
    np.testing.assert_allclose(conversions.wrench_to_array(conversions.array_to_wrench(w)), w)
    np.testing.assert_allclose(conversions.twist_to_array(conversions.array_to_twist(w)), w)
