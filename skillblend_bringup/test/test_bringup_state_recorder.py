"""StateRecorder over real rclpy: peg poses placed on the joint states' (simulated) clock."""
import time

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from ros_testing import wait_for
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from skillblend_bringup.state_recorder_node import StateRecorder

pytestmark = pytest.mark.integration


def _stamp(seconds):
    return Time(sec=int(seconds), nanosec=int(round((seconds % 1) * 1e9)))


def test_peg_poses_are_placed_by_publication_time_not_by_arrival(ros_node):
    recorder = StateRecorder(ros_node)
    joints = ros_node.create_publisher(JointState, '/joint_states', 1000)
    pegs = ros_node.create_publisher(PoseStamped, '/sim/peg_pose', 100)
    wait_for(lambda: joints.get_subscription_count() > 0 and pegs.get_subscription_count() > 0, ros_node, 10.0)
    recorder.start()
    # A driver in fast mode: simulated time runs 5x the wall clock from 100 s; the peg's x is the
    # simulated time / 100. Published without spinning the recorder (a busy study), so all samples
    # arrive in one backlog, topic by topic.
    wall0 = time.monotonic()
    for i in range(400):
        sim = 100.0 + 5.0 * (time.monotonic() - wall0)
        joints.publish(JointState(header=Header(stamp=_stamp(sim)), name=[f'j{k}' for k in range(6)],
                                  position=[sim] * 6))
        if i % 10 == 5:
            pose = PoseStamped()
            pose.pose.position.x = sim / 100.0
            pose.pose.orientation.w = 1.0
            pegs.publish(pose)
        time.sleep(0.002)
    wait_for(lambda: False, ros_node, 3.0)
    recording = recorder.stop()
    assert recording is not None and recording.peg_t.size >= 30
    # each pose's simulated time, as the recorder placed it, is the one it was published at
    sim_of_pose = recording.peg_t + recording.q[0, 0]
    np.testing.assert_allclose(sim_of_pose, recording.peg_position[:, 0] * 100.0, atol=0.05)
