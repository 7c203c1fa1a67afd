"""SkillCommander's execution API against the real sim driver: pollable, cancellable, a result enum."""
import numpy as np
import pytest

from skillblend_bringup.commander_node import CallFailedError, NodeNotRunningError, SkillCommander, TaskResult
from skillblend_driver import ur5e
from skillblend_driver.conversions import arrays_to_joint_trajectory
from skillblend_driver.minimum_jerk import minimum_jerk_move

pytestmark = pytest.mark.integration
GOAL = ur5e.HOME + np.array([0.3, -0.2, 0.2, 0.1, 0.0, 0.4])


@pytest.fixture
def commander(ros_node):
    node = SkillCommander(f'test_commander_{id(ros_node)}', discovery_timeout=20.0)
    yield node
    node.destroy_node()


def _start_driver(launch_node, commander):
    launch_node('skillblend_driver', 'driver', {'backend': 'sim', 'sim.real_time': True})
    assert commander.wait_for_driver(60.0), 'the driver did not come up'   # a bound against a hang


def _move(commander, goal, duration):
    t, q, qd, qdd = minimum_jerk_move(commander.joint_positions(10.0), goal, duration=duration)
    return arrays_to_joint_trajectory(t, q, qd, qdd)


def _poll(commander, limit=600):
    feedback = []
    for _ in range(limit):             # a bound against a hang, not a timing assertion
        if commander.is_task_complete(0.1):
            return feedback
        if commander.feedback() is not None:
            feedback.append(commander.feedback().progress)
    pytest.fail('execution did not complete')


def test_execution_is_pollable_and_ends_succeeded(launch_node, commander):
    _start_driver(launch_node, commander)
    assert commander.result() is TaskResult.UNKNOWN and commander.is_task_complete()
    assert commander.start_execution(_move(commander, GOAL, 1.5))
    assert commander.result() is TaskResult.UNKNOWN
    progress = _poll(commander)
    assert progress and progress == sorted(progress) and 0.0 <= progress[0] < 1.0
    assert commander.result() is TaskResult.SUCCEEDED, commander.result_message().message
    np.testing.assert_allclose(commander.joint_positions(), GOAL, atol=5e-3)
    # a move to where the arm already is is skipped; a real one through move_to succeeds
    assert commander.move_to(GOAL) is None
    assert commander.move_to(ur5e.HOME).success
    # run-time parameters: rclpy refuses what the descriptor's range excludes, the node runs on
    with pytest.raises(CallFailedError, match='start_tolerance out of range'):
        commander.set_driver_parameters(start_tolerance=5.0)
    commander.set_driver_parameters(start_tolerance=0.04)
    assert commander.driver_parameters('start_tolerance') == {'start_tolerance': 0.04}


def test_cancel_and_refusal_end_with_their_result(launch_node, commander):
    _start_driver(launch_node, commander)
    assert commander.start_execution(_move(commander, GOAL, 6.0))
    while commander.feedback() is None:
        assert not commander.is_task_complete(0.1)
    assert commander.cancel()
    _poll(commander)
    assert commander.result() is TaskResult.CANCELED
    q = commander.joint_positions()
    assert np.abs(q - GOAL).max() > 0.05, 'cancelled, yet the arm reached the goal'
    # the arm is far from the first point: the driver refuses, the result says why
    far = ur5e.HOME + 0.5
    t, qs, qd, qdd = minimum_jerk_move(far, far + 0.1, duration=1.0)
    result = commander.execute(arrays_to_joint_trajectory(t, qs, qd, qdd))
    assert not result.success and result.message
    assert commander.result() is TaskResult.FAILED


def test_no_driver_names_the_node(ros_node):
    commander = SkillCommander(f'test_commander_none_{id(ros_node)}', discovery_timeout=0.5)
    try:
        with pytest.raises(NodeNotRunningError, match='driver node is not running'):
            commander.start_execution(arrays_to_joint_trajectory(np.array([0.0, 0.1]), np.vstack([ur5e.HOME] * 2)))
    finally:
        commander.destroy_node()
