"""skillblend_driver: the UR5e model facts, the ROS-free robot interface and its ur_rtde backend.

Quaternions in skillblend are (x, y, z, w) everywhere (scipy ``Rotation`` and geometry_msgs
order); MuJoCo's (w, x, y, z) and UR's rotation vectors are converted only at the backends
and in ``conversions``.
"""
from skillblend_driver import ur5e
from skillblend_driver.robot_interface import RobotBackend, RobotState

__all__ = ['ur5e', 'RobotBackend', 'RobotState']
