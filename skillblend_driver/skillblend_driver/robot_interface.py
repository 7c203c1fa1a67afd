"""The one robot interface the driver node talks to; ur_rtde and MuJoCo implement it.

The driver node owns the 500 Hz loop: each cycle it calls ``read_state``, publishes, sends at
most one command (``servo_j``, ``speed_l`` or ``hold``) and then ``wait_period``. A backend
never runs its own control thread, so both backends behave the same under the node.

Backends are found by name (``backend`` parameter): ``rtde`` is
``skillblend_driver.rtde_backend.RtdeBackend``; ``sim`` is ``skillblend_sim.sim_backend.SimBackend``
(a plugin package that depends on this one, as pluginlib plugins depend on their base).
"""
import abc
import dataclasses

import numpy as np


@dataclasses.dataclass
class RobotState:
    """One sample of the robot state.

    Attributes
    ----------
    time : float
        Backend clock [s] (sim time for MuJoCo, controller timestamp for RTDE).
    q, qd : ndarray, shape (6,)
        Joint positions [rad] and velocities [rad/s].
    tcp_position : ndarray, shape (3,)
        Flange position in the base frame [m].
    tcp_quaternion : ndarray, shape (4,)
        Flange orientation (x, y, z, w) in the base frame.
    wrench : ndarray, shape (6,)
        Raw F/T reading [N, N m], force then torque, in the base frame: the wrench the
        environment (or a person) applies to the flange.
    gripper : float
        Gripper opening, 0 closed ... 1 open.
    protective_stop : bool
        The controller is in protective or emergency stop; no command may be sent.
    connected : bool
        The backend is connected and streaming.
    """

    time: float
    q: np.ndarray
    qd: np.ndarray
    tcp_position: np.ndarray
    tcp_quaternion: np.ndarray
    wrench: np.ndarray
    gripper: float = 1.0
    protective_stop: bool = False
    connected: bool = True


class RobotBackend(abc.ABC):
    """What the driver node needs from a robot. All arrays are in SI units, UR joint order."""

    #: Control period [s].
    period = 0.002

    @abc.abstractmethod
    def connect(self):
        """Connect (with a timeout); raise ``ConnectionError`` with a clear message on failure."""

    @abc.abstractmethod
    def disconnect(self):
        """Stop motion and release the connection. Safe to call twice."""

    @abc.abstractmethod
    def read_state(self):
        """Return the latest :class:`RobotState`."""

    @abc.abstractmethod
    def servo_j(self, q):
        """Command joint positions ``q`` [rad], shape (6,), for the next period (servoJ)."""

    @abc.abstractmethod
    def speed_l(self, twist, acceleration):
        """Command a flange twist [m/s, rad/s], shape (6,), base frame (speedL), with ``acceleration`` [m/s^2]."""

    @abc.abstractmethod
    def hold(self):
        """Hold the current position this period (no new motion command)."""

    @abc.abstractmethod
    def stop(self):
        """Stop any motion now (servoStop / speedStop)."""

    @abc.abstractmethod
    def wait_period(self):
        """Block until the next control period (real time), or advance the simulation by one."""

    def set_gripper(self, position):
        """Move the gripper to ``position`` (0 closed ... 1 open). Raise RuntimeError if absent."""
        raise RuntimeError('this backend has no gripper')

    def zero_ft_sensor(self):
        """Zero the F/T sensor bias (a backend without a bias to zero keeps this no-op)."""
        return None

    def apply_external_wrench(self, wrench):
        """Sim only: apply ``wrench`` [N, N m], shape (6,), base frame, at the flange. RTDE raises."""
        raise RuntimeError('external wrenches can only be applied in simulation')
