"""Teaching demonstrations in simulation over ROS: driver + admittance + recorder + operator.

:func:`teach` is what ``skillblend teach`` and the demo call. For each demonstration it

1. moves the arm to the path's start configuration (a minimum-jerk joint move from the current
   state through ``/driver/execute_trajectory``; skipped when already there),
2. enables admittance (``/admittance/enable``; zeroes the F/T bias),
3. starts the recorder (``/recorder/start``, skill = the path name, demo_id = next free number),
4. has the simulated operator guide the flange along the path (``/operator/teach_demo``),
5. stops the recorder and disables admittance (always, also after an error).

With the sim backend, teaching needs the driver in real-time mode (``sim.real_time``): the
admittance law and the operator's hand count one 2 ms control period per driver message, which
holds in real-time mode (also when the sim falls behind the wall clock) but not in fast mode.
:func:`teach` switches a fast-mode driver to real time for the demos and back afterwards.

The arm is moved only by the admittance controller while recording: the operator applies a
wrench at the simulated flange, the driver's F/T sensor measures it.
"""
import time

import numpy as np
import rclpy
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.action import ActionClient
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool

from skillblend_driver import ur5e
from skillblend_driver.conversions import arrays_to_joint_trajectory
from skillblend_driver.minimum_jerk import minimum_jerk_move
from skillblend_msgs.action import ExecuteTrajectory
from skillblend_msgs.srv import StartRecording, StopRecording, TeachDemo
from skillblend_sim import cell

#: Where each skill path starts (a name of :func:`skillblend_sim.cell.task_configurations`).
PATH_START = {'up_b': 'above_b', 'down_b': 'at_b', 'insert_a': 'approach_a', 'extract_a': 'inserted_a'}

_NODES = {
    '/admittance/enable': 'admittance (ros2 run skillblend_admittance admittance)',
    '/recorder/start': 'recorder (ros2 run skillblend_admittance recorder)',
    '/recorder/stop': 'recorder (ros2 run skillblend_admittance recorder)',
    '/operator/teach_demo': 'operator (ros2 run skillblend_sim operator)',
    '/driver/execute_trajectory': 'driver (ros2 run skillblend_driver driver)',
}


class TeachError(RuntimeError):
    """Teaching failed: a node is missing or a step answered with an error (the message says which)."""


def teach(node, skill, n_demos, seed=0, variation=True, speed_scale=0.0, object_a_offset=(0.0, 0.0, 0.0),
          discovery_timeout=10.0, idle=0.3, on_demo=None):
    """Record ``n_demos`` demonstrations of ``skill`` taught by the simulated operator.

    Parameters
    ----------
    node : rclpy.node.Node
        A node this function may spin (e.g. ``SkillCommander``); it must not be spun elsewhere
        meanwhile. Clients are created on it and destroyed at the end.
    skill : str
        Path name, one of ``up_b``, ``down_b``, ``insert_a``, ``extract_a``; also the skill name
        under which the recorder files the bags.
    n_demos : int
        Number of demonstrations (>= 1).
    seed : int
        Demo ``i`` is taught with operator seed ``seed + i`` (speed, offsets, pauses, noise).
    variation : bool
        False = every demo follows the nominal path and timing (no human-like variation).
    speed_scale : float
        Multiplies the path's nominal speed, 0 = nominal.
    object_a_offset : array_like, shape (3,)
        Displacement of object A [m]; must match the driver's and operator's ``object_a_offset``.
    discovery_timeout : float
        [s] how long to wait for each service / action server.
    idle : float
        [s] recorded at rest before the operator starts and after it lets go (as in real demos).
    on_demo : callable, optional
        Called after each demo as ``on_demo(index, bag_path, teach_response, stop_response)``.

    Returns
    -------
    list of str
        The bag folders, one per demonstration, in order.

    Raises
    ------
    TeachError
        A node is not running (the message names it and how to start it) or a step failed.
    ValueError
        Unknown skill or ``n_demos`` < 1.
    """
    if skill not in PATH_START:
        raise ValueError(f'unknown skill path {skill!r}: use one of {sorted(PATH_START)}')
    if int(n_demos) < 1:
        raise ValueError(f'n_demos must be >= 1, got {n_demos}')
    q_start = cell.task_configurations(cell.CellGeometry(object_a_offset=tuple(object_a_offset)))[PATH_START[skill]]
    session = _Session(node, discovery_timeout)
    bags = []
    restore_fast_mode = False
    try:
        restore_fast_mode = session.ensure_real_time()
        for i in range(int(n_demos)):
            session.move_to(q_start)
            session.sleep(idle)
            session.call('/admittance/enable', SetBool.Request(data=True), 10.0)
            try:
                session.call('/recorder/start', StartRecording.Request(skill=skill, demo_id=''), 10.0)
                try:
                    session.sleep(idle)
                    req = TeachDemo.Request(path=skill, seed=int(seed) + i, speed_scale=float(speed_scale),
                                            variation=bool(variation))
                    taught = session.call('/operator/teach_demo', req, 120.0)
                    session.sleep(idle)
                finally:
                    stop = session.call('/recorder/stop', StopRecording.Request(), 30.0, check=False)
            finally:
                session.call('/admittance/enable', SetBool.Request(data=False), 10.0, check=False)
            if not stop.success:
                raise TeachError(f'/recorder/stop failed: {stop.message}')
            bags.append(stop.bag_path)
            if on_demo is not None:
                on_demo(i, stop.bag_path, taught, stop)
    finally:
        try:
            if restore_fast_mode:
                session.set_real_time(False)
        finally:
            session.close()
    return bags


class _Session:
    """Clients on ``node`` and blocking helpers over them."""

    def __init__(self, node, discovery_timeout):
        self.node = node
        self.timeout = discovery_timeout
        self.clients = {
            '/admittance/enable': node.create_client(SetBool, '/admittance/enable'),
            '/recorder/start': node.create_client(StartRecording, '/recorder/start'),
            '/recorder/stop': node.create_client(StopRecording, '/recorder/stop'),
            '/operator/teach_demo': node.create_client(TeachDemo, '/operator/teach_demo'),
            '/driver/get_parameters': node.create_client(GetParameters, '/driver/get_parameters'),
            '/driver/set_parameters': node.create_client(SetParameters, '/driver/set_parameters'),
        }
        self.action = ActionClient(node, ExecuteTrajectory, '/driver/execute_trajectory')
        self.joint_state = None
        self.sub = node.create_subscription(JointState, '/joint_states', self._on_joint_state, 10)

    def _on_joint_state(self, msg):
        self.joint_state = msg

    def close(self):
        for client in self.clients.values():
            self.node.destroy_client(client)
        self.action.destroy()
        self.node.destroy_subscription(self.sub)

    def sleep(self, duration):
        end = time.monotonic() + duration
        while time.monotonic() < end:
            rclpy.spin_once(self.node, timeout_sec=max(0.0, min(0.05, end - time.monotonic())))

    def call(self, name, request, timeout, check=True):
        client = self.clients[name]
        if not client.wait_for_service(timeout_sec=self.timeout):
            raise TeachError(f'{name} not found within {self.timeout:g} s: is the {_NODES[name]} node running?')
        future = client.call_async(request)
        rclpy.spin_until_future_complete(self.node, future, timeout_sec=timeout)
        if not future.done():
            client.remove_pending_request(future)
            raise TeachError(f'{name} did not answer within {timeout:g} s')
        response = future.result()
        if check and not response.success:
            raise TeachError(f'{name} failed: {response.message}')
        return response

    def _service(self, name, request, timeout=10.0):
        client = self.clients[name]
        if not client.wait_for_service(timeout_sec=self.timeout):
            raise TeachError(f'{name} not found within {self.timeout:g} s: is the driver '
                             f'({_NODES["/driver/execute_trajectory"]}) running?')
        future = client.call_async(request)
        rclpy.spin_until_future_complete(self.node, future, timeout_sec=timeout)
        if not future.done():
            client.remove_pending_request(future)
            raise TeachError(f'{name} did not answer within {timeout:g} s')
        return future.result()

    def ensure_real_time(self):
        """Put a fast-mode sim driver in real-time mode; True if it was in fast mode."""
        values = self._service('/driver/get_parameters',
                               GetParameters.Request(names=['backend', 'sim.real_time'])).values
        if len(values) != 2 or values[0].string_value != 'sim' or values[1].bool_value:
            return False
        self.set_real_time(True)
        return True

    def set_real_time(self, value):
        request = SetParameters.Request(parameters=[Parameter(name='sim.real_time', value=ParameterValue(
            type=ParameterType.PARAMETER_BOOL, bool_value=bool(value)))])
        result = self._service('/driver/set_parameters', request).results
        if not result or not result[0].successful:
            raise TeachError(f'the driver refused sim.real_time={value}: {result[0].reason if result else "no answer"}')

    def joint_positions(self):
        self.joint_state = None
        deadline = time.monotonic() + self.timeout
        while self.joint_state is None and time.monotonic() < deadline:
            rclpy.spin_once(self.node, timeout_sec=0.05)
        if self.joint_state is None:
            driver = _NODES['/driver/execute_trajectory']
            raise TeachError(f'no /joint_states within {self.timeout:g} s: is the {driver} node running?')
        index = {n: i for i, n in enumerate(self.joint_state.name)}
        return np.array([self.joint_state.position[index[n]] for n in ur5e.JOINT_NAMES])

    def move_to(self, q_goal):
        """Minimum-jerk joint move from the current state to ``q_goal`` [rad] (skipped if within 2 mrad)."""
        q_now = self.joint_positions()
        if np.abs(q_now - q_goal).max() < 2e-3:
            return
        if not self.action.wait_for_server(timeout_sec=self.timeout):
            raise TeachError(f'/driver/execute_trajectory not found within {self.timeout:g} s: '
                             f'is the {_NODES["/driver/execute_trajectory"]} node running?')
        t, q, qd, qdd = minimum_jerk_move(q_now, q_goal)
        goal = ExecuteTrajectory.Goal(trajectory=arrays_to_joint_trajectory(t, q, qd, qdd))
        send = self.action.send_goal_async(goal)
        rclpy.spin_until_future_complete(self.node, send, timeout_sec=10.0)
        handle = send.result()
        if handle is None or not handle.accepted:
            raise TeachError('the driver did not accept the move to the path start')
        result = handle.get_result_async()
        rclpy.spin_until_future_complete(self.node, result, timeout_sec=float(t[-1]) + 30.0)
        if not result.done():
            handle.cancel_goal_async()
            raise TeachError('the move to the path start did not finish in time (cancelled)')
        res = result.result().result
        if not res.success:
            raise TeachError(f'the move to the path start failed: {res.message}')
