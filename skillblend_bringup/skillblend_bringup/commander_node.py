"""SkillCommander: a blocking Python API over the skillblend ROS interfaces.

Modelled on nav2_simple_commander's BasicNavigator: a ``Node`` whose methods send a request,
spin until the answer arrives (or a timeout) and return it. Used by the ``skillblend`` command,
the demo pipeline and the teaching routine.
"""
import time

import numpy as np
import rclpy
from action_msgs.msg import GoalStatus
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.action import ActionClient
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool, Trigger

from skillblend_driver import ur5e
from skillblend_msgs.action import ExecuteTrajectory
from skillblend_msgs.srv import (
    GenerateSkill,
    LearnSkill,
    ListSkills,
    SequenceSkills,
    SetGripper,
    StartRecording,
    StopRecording,
)

#: service/action name -> (type, the node that serves it, how to start that node)
INTERFACES = {
    '/lfd/learn_skill': (LearnSkill, 'lfd', 'ros2 run skillblend_lfd lfd'),
    '/lfd/generate_skill': (GenerateSkill, 'lfd', 'ros2 run skillblend_lfd lfd'),
    '/lfd/list_skills': (ListSkills, 'lfd', 'ros2 run skillblend_lfd lfd'),
    '/blend/sequence_skills': (SequenceSkills, 'blend', 'ros2 run skillblend_blend blend'),
    '/recorder/start': (StartRecording, 'recorder', 'ros2 run skillblend_admittance recorder'),
    '/recorder/stop': (StopRecording, 'recorder', 'ros2 run skillblend_admittance recorder'),
    '/admittance/enable': (SetBool, 'admittance', 'ros2 run skillblend_admittance admittance'),
    '/driver/stop': (Trigger, 'driver', 'ros2 run skillblend_driver driver'),
    '/driver/set_gripper': (SetGripper, 'driver', 'ros2 run skillblend_driver driver'),
    '/driver/reset_sim': (Trigger, 'driver', 'ros2 run skillblend_driver driver --ros-args -p backend:=sim'),
    '/driver/set_parameters': (SetParameters, 'driver', 'ros2 run skillblend_driver driver'),
}


class NodeNotRunningError(RuntimeError):
    """A skillblend node that a call needs is not reachable."""


class SkillCommander(Node):
    """Blocking client of the skillblend nodes.

    Parameters
    ----------
    discovery_timeout : float
        [s] how long to wait for a service or action server to appear.
    """

    def __init__(self, node_name='skillblend_commander', discovery_timeout=5.0):
        super().__init__(node_name)
        self.discovery_timeout = discovery_timeout
        self._service_clients = {}
        self._execute = ActionClient(self, ExecuteTrajectory, '/driver/execute_trajectory')
        self._joint_state = None
        self.create_subscription(JointState, '/joint_states', self._on_joint_state, qos_profile_sensor_data)

    # --- generic plumbing
    def _on_joint_state(self, msg):
        self._joint_state = msg

    def _client(self, name):
        if name not in self._service_clients:
            srv_type = INTERFACES[name][0]
            self._service_clients[name] = self.create_client(srv_type, name)
        return self._service_clients[name]

    def _not_running(self, name):
        _, node, how = INTERFACES.get(name, (None, name.strip('/').split('/')[0], ''))
        return NodeNotRunningError(f'the {node} node is not running ({name} not found within '
                              f'{self.discovery_timeout:g} s): start it with `skillblend up`'
                              + (f' or `{how}`' if how else ''))

    def call(self, name, request, timeout=60.0, attempts=1):
        """Call service ``name`` and return the response; NodeNotRunningError / TimeoutError otherwise.

        ``attempts`` > 1 (idempotent requests only) splits ``timeout`` and asks again when no answer
        came: a server that has just appeared can drop its first response, since Fast DDS may not
        have matched the way back yet ("failed to send response (timeout)" in the server's log).
        """
        client = self._client(name)
        if not client.wait_for_service(timeout_sec=self.discovery_timeout):
            raise self._not_running(name)
        for _ in range(attempts):
            future = client.call_async(request)
            rclpy.spin_until_future_complete(self, future, timeout_sec=timeout / attempts)
            if future.done():
                return future.result()
            client.remove_pending_request(future)
        raise TimeoutError(f'{name} did not answer within {timeout:g} s'
                           + (f' ({attempts} attempts)' if attempts > 1 else ''))

    def spin_until(self, predicate, timeout):
        """Spin until ``predicate()`` is true or ``timeout`` [s] passes; return its last value."""
        deadline = time.monotonic() + timeout
        while not predicate() and time.monotonic() < deadline:
            rclpy.spin_once(self, timeout_sec=0.05)
        return predicate()

    def available(self, name):
        return self._client(name).wait_for_service(timeout_sec=self.discovery_timeout)

    # --- lfd
    def learn(self, skill, method, demos, space='joint', n_basis=0, n_components=0, trim_idle=True, timeout=300.0):
        req = LearnSkill.Request(skill=skill, method=method, demos=[str(d) for d in demos], space=space,
                                 n_basis=n_basis, n_components=n_components, trim_idle=trim_idle)
        return self.call('/lfd/learn_skill', req, timeout)

    def generate(self, skill, method, start=(), goal=(), duration=0.0, dt=0.0, timeout=60.0):
        req = GenerateSkill.Request(skill=skill, method=method, start=[float(x) for x in start],
                                    goal=[float(x) for x in goal], duration=float(duration), dt=float(dt))
        return self.call('/lfd/generate_skill', req, timeout)

    def list_skills(self):
        return list(self.call('/lfd/list_skills', ListSkills.Request(), 10.0).skills)

    # --- blend
    def sequence(self, steps, start_configuration, end_configuration=(), options=None, execute=False,
                 timeout=600.0):
        req = SequenceSkills.Request()
        req.steps = list(steps)
        req.start_configuration = [float(x) for x in start_configuration]
        req.end_configuration = [float(x) for x in end_configuration]
        if options is not None:
            req.options = options
        req.execute = bool(execute)
        return self.call('/blend/sequence_skills', req, timeout)

    # --- recorder, admittance
    def start_recording(self, skill, demo_id):
        return self.call('/recorder/start', StartRecording.Request(skill=skill, demo_id=str(demo_id)), 10.0)

    def stop_recording(self):
        return self.call('/recorder/stop', StopRecording.Request(), 30.0)

    def enable_admittance(self, enable):
        return self.call('/admittance/enable', SetBool.Request(data=bool(enable)), 10.0, attempts=3)

    # --- driver
    def stop_robot(self):
        return self.call('/driver/stop', Trigger.Request(), 10.0, attempts=3)

    def reset_sim(self):
        """Sim only: the cell back in its initial state (arm at home, peg in B, gripper open)."""
        return self.call('/driver/reset_sim', Trigger.Request(), 12.0, attempts=3)

    def set_gripper(self, position):
        return self.call('/driver/set_gripper', SetGripper.Request(position=float(position)), 30.0)

    def set_driver_parameters(self, **values):
        """Set driver parameters at run time, e.g. ``set_driver_parameters(**{'sim.real_time': False})``."""
        req = SetParameters.Request()
        for name, value in values.items():
            req.parameters.append(Parameter(name=name, value=_parameter_value(value)))
        result = self.call('/driver/set_parameters', req, 10.0, attempts=3)
        failed = [f'{p.name}: {r.reason}' for p, r in zip(req.parameters, result.results) if not r.successful]
        if failed:
            raise RuntimeError('driver refused parameters: ' + '; '.join(failed))

    def joint_positions(self, timeout=5.0):
        """Latest /joint_states positions in UR joint order [rad], shape (6,)."""
        deadline = time.monotonic() + timeout
        self._joint_state = None
        while self._joint_state is None and time.monotonic() < deadline:
            rclpy.spin_once(self, timeout_sec=0.05)
        if self._joint_state is None:
            raise NodeNotRunningError(f'no /joint_states within {timeout:g} s: '
                                      'is the driver running (`skillblend up`)?')
        index = {n: i for i, n in enumerate(self._joint_state.name)}
        return np.array([self._joint_state.position[index[n]] for n in ur5e.JOINT_NAMES])

    def wait_for_driver(self, timeout=None):
        """True once /driver/execute_trajectory is offered (within ``timeout`` [s])."""
        return self._execute.wait_for_server(timeout_sec=timeout if timeout is not None else self.discovery_timeout)

    def execute(self, trajectory, timeout=None, feedback=None):
        """Execute a JointTrajectory through /driver/execute_trajectory; return the action result.

        ``timeout`` [s] defaults to the trajectory duration + 30 s. ``feedback`` is called with
        each feedback message.
        """
        if not self.wait_for_driver():
            raise NodeNotRunningError('the driver node is not running (/driver/execute_trajectory not found): '
                                 'start it with `skillblend up` or `ros2 run skillblend_driver driver`')
        goal = ExecuteTrajectory.Goal(trajectory=trajectory)
        send = self._execute.send_goal_async(goal, feedback_callback=(lambda m: feedback(m.feedback))
                                             if feedback else None)
        rclpy.spin_until_future_complete(self, send, timeout_sec=10.0)
        handle = send.result()
        if handle is None or not handle.accepted:
            raise RuntimeError('the driver rejected the trajectory goal')
        if timeout is None:
            last = trajectory.points[-1].time_from_start if trajectory.points else None
            timeout = (last.sec + last.nanosec * 1e-9 if last else 0.0) + 30.0
        result_future = handle.get_result_async()
        rclpy.spin_until_future_complete(self, result_future, timeout_sec=timeout)
        if not result_future.done():
            handle.cancel_goal_async()
            raise TimeoutError(f'trajectory execution did not finish within {timeout:g} s (cancelled)')
        wrapped = result_future.result()
        if wrapped.status not in (GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_ABORTED):
            wrapped.result.success = False
        return wrapped.result


def open_commander(node_name='skillblend_commander', discovery_timeout=5.0):
    """Initialise rclpy and return a :class:`SkillCommander` (close it with :func:`close_commander`)."""
    rclpy.init()
    return SkillCommander(node_name, discovery_timeout=discovery_timeout)


def close_commander(commander):
    commander.destroy_node()
    rclpy.try_shutdown()


def _parameter_value(value):
    if isinstance(value, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
    if isinstance(value, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
    if isinstance(value, float):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    if isinstance(value, str):
        return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
    if isinstance(value, list | tuple | np.ndarray):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[float(v) for v in value])
    raise TypeError(f'unsupported parameter value {value!r}')
