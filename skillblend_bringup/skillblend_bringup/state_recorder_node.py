"""Recording the cell's states during an executed run, for its animation (ROS side).

:class:`StateRecorder` subscribes, on a node the caller spins (the study's commander), to the sim
driver's ``/joint_states`` (stamped with the simulated clock) and ``/sim/peg_pose`` (stamped with
the wall clock). Both go through DDS, which stamps every sample with its publication time
(``source_timestamp``, the wall clock of the driver's machine): the joint states give the map from
that time to simulated time, and each peg pose is placed on the simulated clock through it. Not by
order of arrival: a busy subscriber takes queued samples topic by topic, seconds apart under load.
"""
import numpy as np
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import JointState

from skillblend_bringup.animation import StateRecording


class StateRecorder:
    """Keeps joint states and peg poses between :meth:`start` and :meth:`stop`.

    Parameters
    ----------
    node : rclpy.node.Node
        Spun by the caller while the run executes (e.g. ``SkillCommander`` in ``sequence``).
    """

    def __init__(self, node):
        self._active = False
        self._clear()
        # Reliable with deep queues: a busy spin loses no state (the driver publishes reliably).
        node.create_subscription(JointState, '/joint_states', self._on_joints, 1000)
        node.create_subscription(PoseStamped, '/sim/peg_pose', self._on_peg, 100)

    def _clear(self):
        self._t, self._wall, self._q, self._peg_wall, self._peg = [], [], [], [], []

    def _on_joints(self, msg, info):
        if not self._active or len(msg.position) != 6:
            return
        t, wall = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, info['source_timestamp'] * 1e-9
        if self._t and (t <= self._t[-1] or wall <= self._wall[-1]):
            return
        self._t.append(t)
        self._wall.append(wall)
        self._q.append(msg.position)

    def _on_peg(self, msg, info):
        if not self._active:
            return
        p, o = msg.pose.position, msg.pose.orientation
        self._peg_wall.append(info['source_timestamp'] * 1e-9)
        self._peg.append((p.x, p.y, p.z, o.x, o.y, o.z, o.w))

    def start(self):
        """Forget what was recorded and record from now."""
        self._clear()
        self._active = True

    def stop(self):
        """Stop recording; return the :class:`StateRecording` (None when fewer than 2 joint states came)."""
        self._active = False
        if len(self._t) < 2:
            return None
        t, wall = np.asarray(self._t), np.asarray(self._wall)
        peg_wall = np.asarray(self._peg_wall)
        peg = np.asarray(self._peg, float).reshape(-1, 7)
        inside = (peg_wall >= wall[0]) & (peg_wall <= wall[-1])
        peg_t = np.interp(peg_wall[inside], wall, t)  # joint-state wall stamps increase (one publisher)
        return StateRecording(t - t[0], np.asarray(self._q, float), peg_t - t[0], peg[inside, :3], peg[inside, 3:])
