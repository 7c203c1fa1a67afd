"""skillblend_admittance: hand-guiding by admittance control, F/T filtering, demonstration bags.

Cores (no rclpy): :mod:`admittance` (the control law and its safety layer), :mod:`ft_filter`
(bias, tool gravity, low-pass, dead band + log law), :mod:`bag_recorder` (crash-safe rosbag2
bags of serialised messages). Nodes: ``admittance_node`` (``admittance``), ``recorder_node``
(``recorder``).
"""
from skillblend_admittance.admittance import AdmittanceParams, AdmittanceState
from skillblend_admittance.ft_filter import FtFilter, FtFilterParams

__all__ = ['AdmittanceParams', 'AdmittanceState', 'FtFilter', 'FtFilterParams']
