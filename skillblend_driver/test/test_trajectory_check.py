"""Trajectory validation: each rule rejects what it should, with a message naming it."""
import numpy as np
import pytest

from skillblend_driver import ur5e
from skillblend_driver.trajectory_check import TrajectoryError, check_trajectory

NAMES = list(ur5e.JOINT_NAMES)


def smooth(duration=2.0, n=21, amplitude=0.3):
    """Cosine move of every joint from HOME by ``amplitude`` [rad], with exact derivatives."""
    t = np.linspace(0.0, duration, n)
    s = 0.5 * (1 - np.cos(np.pi * t / duration))
    sd = 0.5 * np.pi / duration * np.sin(np.pi * t / duration)
    sdd = 0.5 * (np.pi / duration) ** 2 * np.cos(np.pi * t / duration)
    q = ur5e.HOME + amplitude * s[:, None]
    return t, q, amplitude * np.repeat(sd[:, None], 6, 1), amplitude * np.repeat(sdd[:, None], 6, 1)


def test_valid_trajectory_passes_unchanged():
    t, q, qd, qdd = smooth()
    checked = check_trajectory(NAMES, t, q, qd, qdd, current_q=ur5e.HOME)
    np.testing.assert_array_equal(checked.q, q)
    assert checked.duration == 2.0


def test_permuted_names_are_reordered():
    t, q, qd, _ = smooth()
    q = q + np.arange(6) * 0.01  # distinct columns
    perm = [3, 0, 5, 1, 4, 2]
    checked = check_trajectory([NAMES[i] for i in perm], t, q[:, perm], qd[:, perm],
                               current_q=q[0], start_tolerance=0.05)
    np.testing.assert_array_equal(checked.q, q)
    np.testing.assert_array_equal(checked.qd, qd)


@pytest.mark.parametrize('names, match', [
    (NAMES[:5] + ['gripper_joint'], 'unknown joint names'),
    (NAMES[:5] + [NAMES[0]], 'duplicate'),
])
def test_wrong_names_rejected(names, match):
    t, q, _, _ = smooth()
    with pytest.raises(TrajectoryError, match=match):
        check_trajectory(names, t, q)


def test_missing_joint_rejected():
    t, q, _, _ = smooth()
    with pytest.raises(TrajectoryError, match='positions have shape'):
        check_trajectory(NAMES[:5], t, q)
    with pytest.raises(TrajectoryError, match=r"missing joints \['wrist_3_joint'\]"):
        check_trajectory(NAMES[:5], t, q[:, :5])


def test_non_finite_rejected():
    t, q, qd, _ = smooth()
    q[3, 2] = np.nan
    with pytest.raises(TrajectoryError, match='positions contain non-finite'):
        check_trajectory(NAMES, t, q)
    t2, q2, qd2, _ = smooth()
    qd2[1, 1] = np.inf
    with pytest.raises(TrajectoryError, match='velocities contain non-finite'):
        check_trajectory(NAMES, t2, q2, qd2)


def test_time_must_increase_strictly():
    t, q, _, _ = smooth()
    t[5] = t[4]
    with pytest.raises(TrajectoryError, match='not strictly increasing'):
        check_trajectory(NAMES, t, q)


def test_position_limit_named():
    t, q, _, _ = smooth(amplitude=0.0)
    q[10, 2] = 3.3  # elbow limit is pi
    with pytest.raises(TrajectoryError, match='position limit exceeded: elbow_joint'):
        check_trajectory(NAMES, t, q, current_q=ur5e.HOME)


def test_given_velocity_limit():
    t, q, qd, _ = smooth()
    qd[4, 0] = 3.5
    with pytest.raises(TrajectoryError, match=r'velocity limit exceeded: shoulder_pan_joint reaches 3\.5'):
        check_trajectory(NAMES, t, q, qd)


def test_velocity_limit_from_finite_differences():
    # 1 rad in 0.2 s is 5 rad/s > pi on the mean of the segment, whatever the interpolation.
    t, q, _, _ = smooth(amplitude=1.0, duration=0.2, n=2)
    with pytest.raises(TrajectoryError, match=r'velocity limit exceeded \(finite differences'):
        check_trajectory(NAMES, t, q)


def test_acceleration_limit():
    # amplitude a, duration T: peak acceleration a (pi/T)^2 / 2 = 0.3 * 109.7 / 2 = 16.4 rad/s^2 > 13.96,
    # peak velocity a pi / (2 T) = 1.57 rad/s < pi.
    t, q, qd, qdd = smooth(duration=0.3, n=50, amplitude=0.3)
    assert qdd.max() > ur5e.ACCELERATION_LIMITS[0]
    assert qd.max() < ur5e.VELOCITY_LIMITS[0]
    with pytest.raises(TrajectoryError, match='acceleration limit exceeded'):
        check_trajectory(NAMES, t, q, qd, qdd)
    with pytest.raises(TrajectoryError, match=r'acceleration limit exceeded \(finite differences'):
        check_trajectory(NAMES, t, q)


def test_start_far_from_current_rejected():
    t, q, qd, qdd = smooth()
    current = ur5e.HOME.copy()
    current[4] += 0.2
    with pytest.raises(TrajectoryError, match='start too far.*wrist_2_joint.*0.2000 rad > start_tolerance 0.0500'):
        check_trajectory(NAMES, t, q, qd, qdd, current_q=current, start_tolerance=0.05)
    check_trajectory(NAMES, t, q, qd, qdd, current_q=current, start_tolerance=0.25)


def test_empty_rejected():
    with pytest.raises(TrajectoryError, match='no points'):
        check_trajectory(NAMES, [], np.zeros((0, 6)))
