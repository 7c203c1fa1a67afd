"""SimBackend: still arm, F/T sensor, servoJ tracking, speedL, pacing, gripper, errors."""
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from skillblend_driver import ur5e
from skillblend_driver.robot_interface import RobotBackend
from skillblend_sim import cell
from skillblend_sim.sim_backend import SimBackend


@pytest.fixture
def backend():
    b = SimBackend()
    b.connect()
    yield b
    b.disconnect()


def _hold(backend, seconds):
    for _ in range(int(round(seconds / backend.period))):
        backend.hold()
        backend.wait_period()


def test_is_a_robot_backend_at_500_hz(backend):
    assert isinstance(backend, RobotBackend)
    assert backend.period == pytest.approx(0.002)
    state = backend.read_state()
    np.testing.assert_allclose(state.q, ur5e.HOME)
    position, quaternion = ur5e.flange_pose(state.q)
    np.testing.assert_allclose(state.tcp_position, position, atol=2e-3)
    assert (Rotation.from_quat(state.tcp_quaternion) * Rotation.from_quat(quaternion).inv()).magnitude() < 0.01
    backend.hold()
    backend.wait_period()
    assert backend.read_state().time == pytest.approx(0.002)


def test_still_arm_at_home_does_not_sag(backend):
    _hold(backend, 2.0)
    state = backend.read_state()
    assert state.time == pytest.approx(2.0)
    assert np.abs(state.q - ur5e.HOME).max() < 1e-4
    assert np.abs(state.qd).max() < 1e-3
    # Still and unloaded: the tool's weight is not reported.
    assert np.abs(state.wrench).max() < 0.05


@pytest.mark.parametrize('q', [ur5e.HOME, cell.TASK['approach_a']])
def test_ft_sensor_reads_an_applied_wrench_in_the_base_frame(q):
    backend = SimBackend(q0=q)
    backend.connect()
    _hold(backend, 0.2)
    base = backend.read_state().wrench
    assert np.abs(base).max() < 0.05
    pushes = ([0.0, 0.0, -20.0, 0.0, 0.0, 0.0], [5.0, -3.0, 0.0, 0.0, 0.5, -0.2])
    for push in pushes:
        backend.apply_external_wrench(push)
        _hold(backend, 0.3)
        np.testing.assert_allclose(backend.read_state().wrench, push, atol=0.05 * np.abs(push).max() + 0.02)
    backend.apply_external_wrench(np.zeros(6))
    _hold(backend, 0.3)
    assert np.abs(backend.read_state().wrench).max() < 0.05


def test_zero_ft_sensor_removes_the_current_load(backend):
    backend.apply_external_wrench([0.0, 0.0, -10.0, 0.0, 0.0, 0.0])
    _hold(backend, 0.3)
    backend.zero_ft_sensor()
    _hold(backend, 0.1)
    assert np.abs(backend.read_state().wrench).max() < 0.05
    backend.apply_external_wrench(np.zeros(6))
    _hold(backend, 0.3)
    np.testing.assert_allclose(backend.read_state().wrench[2], 10.0, atol=0.2)


def test_servo_j_tracks_a_smooth_trajectory(backend):
    duration = 2.0
    t = np.arange(1, int(duration / backend.period) + 1) * backend.period
    # A move of up to 0.8 rad per joint with a peak speed of ~1.3 rad/s.
    amplitude = np.array([0.8, -0.4, 0.6, 0.8, 0.8, 0.8])
    trajectory = ur5e.HOME + np.sin(np.pi * t / duration)[:, None] ** 2 * amplitude
    errors = []
    for q in trajectory:
        backend.servo_j(q)
        backend.wait_period()
        errors.append(np.abs(backend.read_state().q - q).max())
    assert max(errors) <= 0.01
    _hold(backend, 0.5)
    np.testing.assert_allclose(backend.read_state().q, trajectory[-1], atol=1e-3)


def test_servo_j_caps_joint_speed_at_the_ur5e_limit(backend):
    # A 1 rad step: the reference moves at the joint speed limit (pi rad/s), so it takes 1/pi s;
    # the servo's own transient may overshoot the speed briefly (less than 15 %).
    target = ur5e.HOME + np.array([1.0, 0, 0, 0, 0, 0])
    trace = []
    for _ in range(500):
        backend.servo_j(target)
        backend.wait_period()
        state = backend.read_state()
        trace.append((state.time, state.q[0] - ur5e.HOME[0], abs(state.qd[0])))
    t, moved, speed = np.array(trace).T
    assert speed.max() <= ur5e.VELOCITY_LIMITS[0] * 1.15
    assert np.interp(0.5, moved, t) == pytest.approx(0.5 / np.pi, abs=0.03)
    assert moved[-1] == pytest.approx(1.0, abs=0.01)


def test_speed_l_moves_the_flange_in_the_commanded_direction_at_the_commanded_speed(backend):
    twist = np.array([0.05, -0.03, 0.04, 0.0, 0.0, 0.0])
    acceleration = 0.5
    start = backend.read_state().tcp_position
    samples = []
    for _ in range(500):
        backend.speed_l(twist, acceleration)
        backend.wait_period()
        samples.append(backend.read_state().tcp_position)
    samples = np.array(samples)
    # Ramp-up takes |v| / a = 0.14 s; measure the velocity over the last 0.5 s.
    velocity = (samples[-1] - samples[-251]) / (250 * backend.period)
    np.testing.assert_allclose(velocity, twist[:3], atol=0.002)
    # Acceleration-limited start: after 0.05 s the flange has moved about a t^2 / 2.
    moved = np.linalg.norm(samples[24] - start)
    assert moved < 0.5 * acceleration * 0.05 ** 2 * 1.5
    # Orientation held (zero angular velocity).
    first = Rotation.from_quat(ur5e.flange_pose(ur5e.HOME)[1])
    assert (Rotation.from_quat(backend.read_state().tcp_quaternion) * first.inv()).magnitude() < 0.01
    backend.stop()
    _hold(backend, 0.3)
    assert np.abs(backend.read_state().qd).max() < 1e-3


def _stop_trace(backend, periods=40):
    """stop(), then hold(); per period after the step: (flange position (3,), q (6,), max |qd|)."""
    backend.stop()
    trace = []
    for _ in range(periods):
        backend.wait_period()
        state = backend.read_state()
        trace.append((state.tcp_position, state.q, np.abs(state.qd).max()))
        backend.hold()
    return trace


@pytest.mark.parametrize('a', [10.0, 2.0])
def test_stop_after_speed_l_ramps_the_twist_down_at_the_stop_deceleration(a):
    # As speedStop(a): from v the flange slows by a every second and is at rest after v / a.
    backend = SimBackend(stop_deceleration=a)
    backend.connect()
    v = 0.05
    for _ in range(300):
        backend.speed_l(np.array([v, 0, 0, 0, 0, 0]), 1.0)
        backend.wait_period()
    start = backend.read_state().tcp_position
    trace = _stop_trace(backend, periods=int(2 * v / a / backend.period) + 20)
    positions = np.array([start] + [p for p, _, _ in trace])
    speeds = np.linalg.norm(np.diff(positions, axis=0), axis=1) / backend.period
    # The twist of period k (from 0) is already reduced k + 1 times.
    expected = np.maximum(0.0, v - a * backend.period * np.arange(1, len(speeds) + 1))
    np.testing.assert_allclose(speeds, expected, atol=0.1 * v)
    assert np.all(np.diff(speeds[:int(v / a / backend.period)]) < 0)  # slowing down all the way
    assert trace[-1][2] < 5e-3


def test_stop_after_servo_motion_brings_all_joints_to_rest_together():
    # As servoStop(a): the fastest joint decelerates at a, the others in proportion (one line).
    a = 10.0
    backend = SimBackend(stop_deceleration=a)
    backend.connect()
    qd = np.array([0.4, -0.2, 0.3, 0.1, -0.4, 0.2])
    q = ur5e.HOME.copy()
    for _ in range(250):
        q = q + qd * backend.period
        backend.servo_j(q)
        backend.wait_period()
    start = backend.read_state().q
    trace = _stop_trace(backend, periods=60)
    qs = np.array([q for _, q, _ in trace])
    travel = qs[-1] - start
    # Rest-to-rest distance of each joint at deceleration a |qd_i| / max|qd|: qd_i * t_stop / 2.
    np.testing.assert_allclose(travel, qd * (0.4 / a) / 2, atol=0.003)
    n = int(round(0.4 / a / backend.period))
    assert max(s for _, _, s in trace[n + 3:]) < 0.01
    with pytest.raises(ValueError, match='stop_deceleration'):
        SimBackend(stop_deceleration=0.0)


def test_speed_l_rotates_about_the_commanded_axis(backend):
    twist = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.3])
    start = backend.read_state()
    for _ in range(500):
        backend.speed_l(twist, 1.0)
        backend.wait_period()
    end = backend.read_state()
    turn = Rotation.from_quat(end.tcp_quaternion) * Rotation.from_quat(start.tcp_quaternion).inv()
    # 1 s at up to 0.3 rad/s after a 0.3 s ramp at 1 rad/s^2: 0.3 * (1 - 0.15) = 0.255 rad about +z.
    np.testing.assert_allclose(turn.as_rotvec(), [0, 0, 0.255], atol=0.01)
    np.testing.assert_allclose(end.tcp_position, start.tcp_position, atol=2e-3)


def test_real_time_mode_keeps_wall_clock_pace():
    backend = SimBackend(real_time=True)
    backend.connect()
    start = time.monotonic()
    _hold(backend, 0.5)
    elapsed = time.monotonic() - start
    assert elapsed == pytest.approx(0.5, abs=0.06)
    backend.real_time = False
    start = time.monotonic()
    _hold(backend, 0.5)
    assert time.monotonic() - start < elapsed


def test_gripper_closes_and_opens(backend):
    assert backend.read_state().gripper == pytest.approx(1.0, abs=0.02)
    backend.set_gripper(0.0)
    _hold(backend, 1.0)
    assert backend.read_state().gripper < 0.05
    backend.set_gripper(1.0)
    _hold(backend, 1.0)
    assert backend.read_state().gripper > 0.95
    with pytest.raises(ValueError, match='0 closed'):
        backend.set_gripper(1.5)


def test_bad_commands_raise_clear_errors(backend):
    with pytest.raises(ValueError, match='6 finite'):
        backend.servo_j([0.0, np.nan, 0, 0, 0, 0])
    with pytest.raises(ValueError, match='joint limits'):
        backend.servo_j([0, 0, 4.0, 0, 0, 0])
    with pytest.raises(ValueError, match='6 finite'):
        backend.speed_l([0.1, 0, 0], 0.5)
    with pytest.raises(ValueError, match='acceleration'):
        backend.speed_l(np.zeros(6), 0.0)
    with pytest.raises(ValueError, match='external wrench'):
        backend.apply_external_wrench([1.0])
    idle = SimBackend()
    with pytest.raises(ConnectionError, match='connect'):
        idle.servo_j(ur5e.HOME)
    assert idle.read_state().connected is False


def test_reset_and_object_poses(backend):
    poses = backend.object_poses()
    assert set(poses) == {'peg', 'object_a', 'object_b'}
    g = cell.CellGeometry()
    np.testing.assert_allclose(poses['object_a'][0], g.object_a.position)
    np.testing.assert_allclose(poses['peg'][0], g.peg_start.position, atol=1e-9)
    backend.reset(cell.TASK['above_b'])
    np.testing.assert_allclose(backend.read_state().q, cell.TASK['above_b'])
    assert backend.read_state().time == 0.0
    shifted = SimBackend(object_a_offset=(0.0, 0.03, 0.0))
    np.testing.assert_allclose(shifted.object_poses()['object_a'][0], g.object_a.position + [0, 0.03, 0])
