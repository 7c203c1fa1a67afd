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


# -- the bypasses: whatever the message carries, the commanded path is checked ---------

ZERO = np.zeros((3, 6))


def test_a_1_rad_step_in_10_ms_claiming_rest_is_refused():
    t = np.array([0.0, 0.01, 1.0])
    q = np.array([ur5e.HOME, ur5e.HOME + [1, 0, 0, 0, 0, 0], ur5e.HOME + [1, 0, 0, 0, 0, 0]])
    with pytest.raises(TrajectoryError, match=r'velocities disagree with the positions: shoulder_pan_joint claims 0 '
                                              r'rad/s .* positions change at 100 rad/s'):
        check_trajectory(NAMES, t, q, ZERO, ZERO, current_q=ur5e.HOME)


@pytest.mark.parametrize('speed', [5.0, 0.5])
def test_positions_moving_while_claiming_rest_are_refused(speed):
    # 0.5 rad/s is within every limit: only the consistency of the claim catches it.
    t = np.linspace(0.0, 0.5, 26)
    q = ur5e.HOME + np.outer(speed * t, [1, 0, 0, 0, 0, 0])
    with pytest.raises(TrajectoryError, match=rf'velocities disagree .* claims 0 rad/s .* at {speed:g} rad/s'):
        check_trajectory(NAMES, t, q, np.zeros_like(q), np.zeros_like(q), current_q=ur5e.HOME)


def test_accelerations_inconsistent_with_the_velocities_are_refused():
    t, q, qd, qdd = smooth(duration=1.0, n=101, amplitude=0.5)  # up to 2.5 rad/s^2, claimed 0
    with pytest.raises(TrajectoryError, match='accelerations disagree with the velocities'):
        check_trajectory(NAMES, t, q, qd, np.zeros_like(qdd), current_q=ur5e.HOME)


def test_a_first_point_due_1_us_after_the_start_is_refused():
    # 0.045 rad is inside start_tolerance, but the inserted start segment would cover it in 1 us.
    t, q, qd, qdd = smooth()
    current = ur5e.HOME - [0.045, 0, 0, 0, 0, 0]
    with pytest.raises(TrajectoryError, match=r'velocity limit exceeded in the move from the current joint state to '
                                              r'the first point: shoulder_pan_joint reaches 22\.5 rad/s'):
        check_trajectory(NAMES, t + 1e-6, q, qd, qdd, current_q=current)
    # the same start given time: 0.045 rad in 1 s from rest
    check_trajectory(NAMES, t + 1.0, q, qd, qdd, current_q=current)


def test_a_velocity_step_from_rest_is_refused_by_the_jerk_check():
    # 0.2 rad/s at once from rest: within the velocity and (at 50 Hz) acceleration limits, but a
    # step; measured at 50 Hz its jerk reads 0.2 / 0.02^2 / 2 = 500 rad/s^3.
    t = np.linspace(0.0, 1.0, 51)
    q = ur5e.HOME + np.outer(0.2 * t, np.ones(6))
    with pytest.raises(TrajectoryError, match='jerk limit exceeded from the current motion of the arm into the '
                                              'trajectory: .* -?500 rad/s'):
        check_trajectory(NAMES, t, q, current_q=ur5e.HOME)
    # ... and one that ends moving stops in one period
    t, q, qd, qdd = smooth()
    with pytest.raises(TrajectoryError, match='at the end'):
        check_trajectory(NAMES, t[:15], q[:15], qd[:15], qdd[:15], current_q=ur5e.HOME)


def test_a_sampled_smooth_plan_passes_and_the_arm_motion_before_it_counts():
    t, q, qd, qdd = smooth()
    check_trajectory(NAMES, t, q, qd, qdd, current_q=ur5e.HOME, current_qd=np.zeros(6))
    # the arm still moving at 0.3 rad/s when a trajectory from rest starts: a velocity step
    with pytest.raises(TrajectoryError, match='from the current motion of the arm'):
        check_trajectory(NAMES, t, q, qd, qdd, current_q=ur5e.HOME, current_qd=np.full(6, 0.3))


def test_every_accepted_setpoint_is_within_the_limits():
    # Independent of the check's own code: sample the streamer for an accepted trajectory and
    # measure at 50 Hz from positions, as the project's smoothness rule says.
    from skillblend_driver.trajectory_streamer import TrajectoryStreamer

    t, q, qd, qdd = smooth(duration=1.0, n=51, amplitude=0.5)
    current = ur5e.HOME + 0.03
    checked = check_trajectory(NAMES, t, q, qd, qdd, current_q=current)
    path = TrajectoryStreamer(checked, current, 0.002).planned_path()
    assert np.abs(np.diff(path, axis=0)).max() / 0.002 <= np.pi
    p50 = path[::10]
    a = np.diff(p50, 2, axis=0) / 0.02 ** 2
    assert np.abs(a).max() <= ur5e.ACCELERATION_LIMITS[0]
