"""ROS messages <-> ndarrays, shared by every node. No rclpy here, only message classes.

Quaternions are (x, y, z, w) on both sides.
"""
import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from skillblend_driver import ur5e


def seconds_to_duration(t):
    """Time [s] as builtin_interfaces/Duration (rounded to the nanosecond, carry included)."""
    ns = int(round(float(t) * 1e9))
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def duration_to_seconds(d):
    return d.sec + d.nanosec * 1e-9


def arrays_to_joint_trajectory(t, q, qd=None, qdd=None, joint_names=ur5e.JOINT_NAMES):
    """Build a JointTrajectory.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time from start [s].
    q, qd, qdd : ndarray, shape (n, dof)
        Positions [rad], velocities [rad/s], accelerations [rad/s^2]; qd/qdd optional.
    """
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    msg = JointTrajectory()
    msg.joint_names = list(joint_names)
    points = []
    for i in range(len(t)):
        p = JointTrajectoryPoint()
        p.positions = q[i].tolist()
        if qd is not None:
            p.velocities = np.asarray(qd[i], dtype=float).tolist()
        if qdd is not None:
            p.accelerations = np.asarray(qdd[i], dtype=float).tolist()
        p.time_from_start = seconds_to_duration(t[i])
        points.append(p)
    msg.points = points
    return msg


def joint_trajectory_to_arrays(msg):
    """Return ``(t, q, qd, qdd)`` from a JointTrajectory; qd/qdd are None when any point lacks them.

    Returns
    -------
    t : ndarray, shape (n,)
    q : ndarray, shape (n, dof)
    qd, qdd : ndarray, shape (n, dof), or None
    """
    n = len(msg.points)
    dof = len(msg.joint_names)
    t = np.array([duration_to_seconds(p.time_from_start) for p in msg.points], dtype=float)
    q = np.array([list(p.positions) for p in msg.points], dtype=float).reshape(n, -1) if n else np.zeros((0, dof))

    def optional(field):
        rows = [list(getattr(p, field)) for p in msg.points]
        if n == 0 or any(len(r) != q.shape[1] for r in rows):
            return None
        return np.array(rows, dtype=float)

    return t, q, optional('velocities'), optional('accelerations')


def pose_to_arrays(msg):
    """PoseStamped -> (position (3,), quaternion (4,) x y z w)."""
    p, o = msg.pose.position, msg.pose.orientation
    return np.array([p.x, p.y, p.z]), np.array([o.x, o.y, o.z, o.w])


def arrays_to_pose(position, quaternion, stamp=None, frame_id='base'):
    msg = PoseStamped()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in position)
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in quaternion)
    return msg


def wrench_to_array(msg):
    """WrenchStamped -> ndarray (6,) [N, N m], force then torque."""
    f, m = msg.wrench.force, msg.wrench.torque
    return np.array([f.x, f.y, f.z, m.x, m.y, m.z])


def array_to_wrench(w, stamp=None, frame_id='base'):
    msg = WrenchStamped()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    f, m = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z, m.x, m.y, m.z = (float(v) for v in w)
    return msg


def twist_to_array(msg):
    """TwistStamped -> ndarray (6,) [m/s, rad/s], linear then angular."""
    v, w = msg.twist.linear, msg.twist.angular
    return np.array([v.x, v.y, v.z, w.x, w.y, w.z])


def array_to_twist(t, stamp=None, frame_id='base'):
    msg = TwistStamped()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    v, w = msg.twist.linear, msg.twist.angular
    v.x, v.y, v.z, w.x, w.y, w.z = (float(x) for x in t)
    return msg
