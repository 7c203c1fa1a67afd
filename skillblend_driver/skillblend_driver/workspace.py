"""Workspace box for twist commands, ROS-free: brake so as to stop AT the boundary, not after it.

Every cycle the commanded twist (of the TCP, base frame, as speedL takes it) is limited so that
neither the TCP (the tool tip, when the TCP offset says where it is) nor the flange could cross
the box: along each axis, a point at distance ``d`` from a face may move toward it at most at
``sqrt(2 a d)``, the speed from which a deceleration ``a`` (the speedL acceleration) stops it
at the face. Motion away from a face, or along it, is never limited; a point already outside
may only move back in.
"""
import dataclasses

import numpy as np
from scipy.spatial.transform import Rotation


@dataclasses.dataclass
class Workspace:
    """An axis-aligned box in the base frame and the tool geometry it applies to.

    Attributes
    ----------
    lower, upper : ndarray, shape (3,)
        Box corners [m], base frame.
    tcp_offset : ndarray, shape (6,)
        Flange -> TCP [m, rotation vector rad], as PolyScope's TCP (setTcp).
    """

    lower: np.ndarray
    upper: np.ndarray
    tcp_offset: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(6))

    def __post_init__(self):
        self.lower = np.asarray(self.lower, dtype=float).reshape(3)
        self.upper = np.asarray(self.upper, dtype=float).reshape(3)
        self.tcp_offset = np.asarray(self.tcp_offset, dtype=float).reshape(6)
        if not np.all(np.isfinite(self.lower)) or not np.all(np.isfinite(self.upper)) \
                or np.any(self.upper <= self.lower):
            raise ValueError(f'workspace box needs finite lower < upper on every axis, got {self.lower.tolist()} '
                             f'... {self.upper.tolist()}')

    def points(self, tcp_position, tcp_quaternion):
        """TCP and flange positions [m], shape (2, 3), from the TCP pose (quaternion x, y, z, w)."""
        tcp = np.asarray(tcp_position, dtype=float)
        flange_rotation = Rotation.from_quat(tcp_quaternion) * Rotation.from_rotvec(self.tcp_offset[3:]).inv()
        return np.array([tcp, tcp - flange_rotation.apply(self.tcp_offset[:3])])

    def limit(self, twist, tcp_position, tcp_quaternion, deceleration):
        """The twist [m/s, rad/s], shape (6,), with its linear part braked at the box.

        Parameters
        ----------
        twist : ndarray, shape (6,)
            TCP twist, base frame.
        tcp_position : ndarray, shape (3,)
            Measured TCP position [m].
        tcp_quaternion : ndarray, shape (4,)
            Measured TCP orientation (x, y, z, w).
        deceleration : float
            Braking deceleration [m/s^2] (the speedL acceleration).

        Returns
        -------
        twist : ndarray, shape (6,)
        """
        twist = np.asarray(twist, dtype=float).copy()
        points = self.points(tcp_position, tcp_quaternion)
        arms = points - points[0]
        velocities = twist[:3] + np.cross(twist[3:], arms)  # of each point
        for axis in range(3):
            up = np.sqrt(2.0 * deceleration * np.maximum(self.upper[axis] - points[:, axis], 0.0))
            down = np.sqrt(2.0 * deceleration * np.maximum(points[:, axis] - self.lower[axis], 0.0))
            excess_up = np.max(velocities[:, axis] - up)
            excess_down = np.max(-down - velocities[:, axis])
            if excess_up > 0:
                twist[axis] -= excess_up
                velocities[:, axis] -= excess_up
            elif excess_down > 0:
                twist[axis] += excess_down
                velocities[:, axis] += excess_down
        return twist
