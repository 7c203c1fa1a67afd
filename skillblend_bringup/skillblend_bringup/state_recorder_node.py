"""Recording the cell's states during an executed run, for its animation (ROS side).

:class:`StateRecorder` subscribes, on a node the caller spins (the study's commander), to the sim
driver's ``/joint_states`` (stamped with the simulated clock) and ``/sim/peg_pose``. Each peg pose
is given the time of the latest joint state received before it: the driver publishes both from
its control loop, and its object poses carry the wall clock, not the simulated one.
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
        self._t, self._q, self._peg_t, self._peg = [], [], [], []

    def _on_joints(self, msg):
        if not self._active or len(msg.position) != 6:
            return
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        if self._t and t <= self._t[-1]:
            return
        self._t.append(t)
        self._q.append(msg.position)

    def _on_peg(self, msg):
        if not self._active or not self._t:
            return
        p, o = msg.pose.position, msg.pose.orientation
        self._peg_t.append(self._t[-1])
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
        t0 = self._t[0]
        peg = np.asarray(self._peg, float).reshape(-1, 7)
        return StateRecording(np.asarray(self._t) - t0, np.asarray(self._q, float), np.asarray(self._peg_t) - t0,
                              peg[:, :3], peg[:, 3:])
