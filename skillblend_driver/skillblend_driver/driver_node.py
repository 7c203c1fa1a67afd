"""Node ``driver``: the UR5e over one of two backends, ``sim`` (MuJoCo) or ``rtde`` (ur_rtde).

Translation only: parameters and messages in, :class:`~skillblend_driver.control_loop.ControlLoop`
(the 500 Hz control thread) underneath. Topics: ``/joint_states``, ``/tcp_pose``, ``/wrench`` out,
``/cmd_twist`` in (speedL, watchdog); sim only: ``/sim/external_wrench`` in and
``/sim/{peg,object_a,object_b}_pose`` out. Action ``~/execute_trajectory``, services ``~/stop``,
``~/set_gripper``, ``~/zero_ft_sensor``.
"""
import importlib
import math
import sys
import time

import numpy as np
import rclpy.logging
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from skillblend_driver import conversions, ur5e
from skillblend_driver.control_loop import ControlLoop, LoopOptions, TrajectoryJob
from skillblend_driver.node_main import spin_node
from skillblend_driver.subscriber_node import SubscriberNode
from skillblend_driver.trajectory_check import TrajectoryError, check_trajectory
from skillblend_msgs.action import ExecuteTrajectory
from skillblend_msgs.srv import SetGripper

# (name, default, description, changeable at run time)
PARAMETERS = (
    ('backend', 'sim', '"sim" (MuJoCo, skillblend_sim) or "rtde" (ur_rtde, the real arm)', False),
    ('robot_ip', '', 'UR controller IP address or hostname (rtde only); the only address contacted', False),
    ('control_rate', 500.0, 'control loop rate [Hz] (rtde update frequency; the sim steps at 500 Hz)', False),
    ('start_tolerance', 0.05, 'max |first point - current joint state| per joint [rad]', True),
    ('watchdog_timeout', 0.05, 'twist commands older than this stop the arm [s]', False),
    ('stop_deceleration', 10.0, 'a of every stop, as speedStop [m/s^2] after twists, servoStop [rad/s^2] '
     'otherwise (both backends)', False),
    ('feedback_rate', 25.0, 'action feedback rate [Hz]', False),
    ('rt_priority', 0, 'SCHED_FIFO priority 1 ... 99 of the control thread when paced in real time '
     '(and of the ur_rtde threads); 0 = normal scheduling', False),
    ('publish_rate', 500.0, 'max wall-clock rate of the state topics when sim.real_time is false [Hz]', False),
    ('twist.acceleration', 0.5, 'speedL acceleration [m/s^2]', True),
    ('twist.max_linear_speed', 0.5, 'commanded linear speeds above this are scaled down [m/s]', False),
    ('twist.max_angular_speed', 1.5, 'commanded angular speeds above this are scaled down [rad/s]', False),
    ('rtde.lookahead_time', 0.1, 'servoJ lookahead time [s], 0.03 ... 0.2', False),
    ('rtde.gain', 300.0, 'servoJ proportional gain, 100 ... 2000', False),
    ('rtde.connect_timeout', 5.0, 'connection timeout [s] (probes, and each ur_rtde interface)', False),
    ('rtde.reconnect_interval', 2.0, 'time between reconnection attempts [s]', False),
    ('rtde.payload_mass', -1.0, 'payload set on connect [kg]; negative = leave the controller setting', False),
    ('rtde.payload_cog', [0.0, 0.0, 0.0], 'payload centre of gravity from the flange [m]', False),
    ('rtde.watchdog_frequency', 10.0, 'robot-side RTDE watchdog minimum frequency [Hz]; 0 = off', False),
    ('rtde.gripper.enabled', False, 'Robotiq 2F-85 through its URCap socket on robot_ip', False),
    ('rtde.gripper.port', 63352, 'Robotiq URCap socket port', False),
    ('rtde.gripper.timeout', 1.0, 'timeout of each gripper command [s]', False),
    ('rtde.gripper.speed', 255, 'gripper speed register, 0 ... 255', False),
    ('rtde.gripper.force', 100, 'gripper force register, 0 ... 255', False),
    ('sim.real_time', True, 'true: 500 Hz wall-clock pace; false: as fast as possible', True),
    ('sim.object_a_offset', [0.0, 0.0, 0.0], 'translation of object A from its nominal place [m]', False),
    ('sim.external_wrench_timeout', 0.05, '/sim/external_wrench older than this is removed [s]', False),
    ('sim.object_rate', 30.0, 'rate of the /sim/*_pose topics [Hz]', False),
    ('sim.ft_noise', 0.0, 'F/T force noise standard deviation [N] (torque x 0.01 m)', False),
    ('sim.seed', 0, 'seed of the F/T noise', False),
    ('sim.viewer', False, 'open MuJoCo\'s interactive viewer on the cell (needs a display; without one the '
     'driver says so once and runs on)', False),
)
OBJECT_TOPICS = {'peg': '/sim/peg_pose', 'object_a': '/sim/object_a_pose', 'object_b': '/sim/object_b_pose'}


def _make_backend(p):
    """The backend named by the parameters ``p``; SystemExit with the reason when impossible."""
    if p['backend'] == 'sim':
        try:
            # MuJoCo takes its GL backend from MUJOCO_GL when first imported: the viewer's window
            # needs glfw; otherwise keep the environment's (tools/env.sh: egl).
            importlib.import_module('skillblend_sim.gl').configure('glfw' if p['sim.viewer'] else None)
            module = importlib.import_module('skillblend_sim.sim_backend')
        except ImportError as exc:
            raise SystemExit(f'backend "sim" needs the skillblend_sim package: {exc}') from exc
        try:
            backend = module.SimBackend(real_time=p['sim.real_time'], object_a_offset=p['sim.object_a_offset'],
                                        ft_noise=p['sim.ft_noise'], seed=p['sim.seed'],
                                        stop_deceleration=p['stop_deceleration'], viewer=p['sim.viewer'])
            if backend.viewer_problem:
                rclpy.logging.get_logger('driver').warning(
                    f'sim.viewer: no live viewer: {backend.viewer_problem}; the simulation runs on without it')
            return backend
        except ValueError as exc:
            raise SystemExit(f'driver: bad sim parameters: {exc}') from exc
    if p['backend'] == 'rtde':
        from skillblend_driver.robotiq_gripper import RobotiqGripper
        from skillblend_driver.rtde_backend import RtdeBackend, validate_robot_ip

        try:
            host = validate_robot_ip(p['robot_ip'])
            gripper = None
            if p['rtde.gripper.enabled']:
                gripper = RobotiqGripper(host, port=p['rtde.gripper.port'], timeout=p['rtde.gripper.timeout'],
                                         speed=p['rtde.gripper.speed'], force=p['rtde.gripper.force'])
            return RtdeBackend(
                robot_ip=host, lookahead_time=p['rtde.lookahead_time'], gain=p['rtde.gain'],
                connect_timeout=p['rtde.connect_timeout'], frequency=p['control_rate'],
                payload_mass=p['rtde.payload_mass'] if p['rtde.payload_mass'] >= 0 else None,
                payload_cog=p['rtde.payload_cog'], watchdog_frequency=p['rtde.watchdog_frequency'],
                stop_deceleration=p['stop_deceleration'], gripper=gripper, rt_priority=p['rt_priority'])
        except ValueError as exc:
            raise SystemExit(f'driver: bad rtde parameters: {exc}') from exc
    raise SystemExit(f'driver: unknown backend {p["backend"]!r}; use "sim" or "rtde"')


class DriverNode(Node):
    def __init__(self):
        super().__init__('driver')
        self.p = {}
        for name, default, description, dynamic in PARAMETERS:
            self.declare_parameter(name, default, ParameterDescriptor(description=description, read_only=not dynamic))
            self.p[name] = self.get_parameter(name).value
        self.backend = _make_backend(self.p)
        self.is_sim = self.p['backend'] == 'sim'
        if abs(self.p['control_rate'] * self.backend.period - 1.0) > 1e-6:
            self.get_logger().warn(f'control_rate {self.p["control_rate"]} Hz: the {self.p["backend"]} backend '
                                   f'runs at {1.0 / self.backend.period:.0f} Hz')
        self._min_publish_gap = 0.95 / self.p['publish_rate'] if self.p['publish_rate'] > 0 else 0.0
        self._last_publish = 0.0

        self._js = JointState(name=list(ur5e.JOINT_NAMES))
        self._pose = PoseStamped()
        self._pose.header.frame_id = 'base'
        self._wrench = WrenchStamped()
        self._wrench.header.frame_id = 'base'
        # Depth 100 (0.2 s at 500 Hz): a subscriber that stalls briefly (the recorder) loses nothing.
        self.joint_pub = self.create_publisher(JointState, '/joint_states', 100)
        self.pose_pub = self.create_publisher(PoseStamped, '/tcp_pose', 100)
        self.wrench_pub = self.create_publisher(WrenchStamped, '/wrench', 100)
        self._sim_epoch_ns = None
        self._last_stamp_ns = 0
        self.object_pubs = {}
        if self.is_sim:
            self.object_pubs = {k: self.create_publisher(PoseStamped, t, 10) for k, t in OBJECT_TOPICS.items()}

        options = LoopOptions(watchdog_timeout=self.p['watchdog_timeout'],
                              twist_acceleration=self.p['twist.acceleration'],
                              external_wrench_timeout=self.p['sim.external_wrench_timeout'],
                              object_rate=self.p['sim.object_rate'],
                              reconnect_interval=self.p['rtde.reconnect_interval'],
                              rt_priority=self.p['rt_priority'])
        self.loop = ControlLoop(self.backend, options, on_state=self.publish_state,
                                on_objects=self.publish_objects if self.is_sim else None, log=self._log)

        commands = [(TwistStamped, '/cmd_twist', self.on_twist, 10)]
        if self.is_sim:
            commands.append((WrenchStamped, '/sim/external_wrench', self.on_external_wrench, 10))
        # Their own executor thread: the watchdog counts from receipt (see subscriber_node).
        self.commands = SubscriberNode(self, commands, 'commands')
        group = ReentrantCallbackGroup()
        self.action = ActionServer(self, ExecuteTrajectory, '~/execute_trajectory', self.execute,
                                   goal_callback=lambda goal: GoalResponse.ACCEPT,
                                   cancel_callback=lambda goal: CancelResponse.ACCEPT, callback_group=group)
        self.create_service(Trigger, '~/stop', self.on_stop, callback_group=group)
        self.create_service(SetGripper, '~/set_gripper', self.on_set_gripper, callback_group=group)
        self.create_service(Trigger, '~/zero_ft_sensor', self.on_zero_ft, callback_group=group)
        if self.is_sim:
            self.create_service(Trigger, '~/reset_sim', self.on_reset_sim, callback_group=group)
        self.add_on_set_parameters_callback(self.on_parameters)
        self.loop.start()
        self.get_logger().info(f'driver up: backend {self.p["backend"]}, period {self.backend.period * 1e3:.1f} ms')

    def _log(self, level, message):
        # One call site per severity: rclpy refuses a severity change at a call site.
        logger = self.get_logger()
        if level == 'error':
            logger.error(message, throttle_duration_sec=1.0)
        elif level == 'warn':
            logger.warn(message, throttle_duration_sec=1.0)
        else:
            logger.info(message)

    # -- loop thread callbacks ----------------------------------------------------------------
    def _publish(self, publisher, msg):
        try:
            publisher.publish(msg)
        except Exception:  # noqa: BLE001 SIGINT invalidates the context before the loop stops
            if self.context.ok():
                raise

    def publish_state(self, state):
        if not self.context.ok():
            return
        if self.is_sim and not self.p['sim.real_time'] and self._min_publish_gap > 0:
            # Fast mode: the loop runs far above 500 Hz; do not flood DDS.
            now = time.monotonic()
            if now - self._last_publish < self._min_publish_gap:
                return
            self._last_publish = now
        # The three messages are reused (publish serialises them at once): at 500 Hz the
        # construction of fresh messages costs as much as the publishing.
        stamp = self._state_stamp(state)
        js, pose, wrench = self._js, self._pose, self._wrench
        js.header.stamp = pose.header.stamp = wrench.header.stamp = stamp
        js.position = state.q.tolist()
        js.velocity = state.qd.tolist()
        p, o = pose.pose.position, pose.pose.orientation
        p.x, p.y, p.z = state.tcp_position.tolist()
        o.x, o.y, o.z, o.w = state.tcp_quaternion.tolist()
        f, m = wrench.wrench.force, wrench.wrench.torque
        f.x, f.y, f.z, m.x, m.y, m.z = state.wrench.tolist()
        self._publish(self.joint_pub, js)
        self._publish(self.pose_pub, pose)
        self._publish(self.wrench_pub, wrench)

    def _state_stamp(self, state):
        """Header stamp of a state sample.

        Real arm: the ROS clock. Sim: a clock that advances with *simulated* time, anchored to
        the ROS clock at the first sample, so that recorded demonstrations and executions keep
        the simulated timing when the sim runs slower (a loaded machine) or faster (fast mode)
        than real time.
        """
        if not self.is_sim:
            return self.get_clock().now().to_msg()
        sim_ns = int(round(state.time * 1e9))
        if self._sim_epoch_ns is None:
            self._sim_epoch_ns = self.get_clock().now().nanoseconds - sim_ns
        elif self._sim_epoch_ns + sim_ns <= self._last_stamp_ns:
            # Sim time went back (a reset): continue the stamp clock, stamps never go back.
            self._sim_epoch_ns = self._last_stamp_ns + int(round(self.backend.period * 1e9)) - sim_ns
        ns = self._sim_epoch_ns + sim_ns
        self._last_stamp_ns = ns
        return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def publish_objects(self, poses):
        if not self.context.ok():
            return
        stamp = self.get_clock().now().to_msg()
        for name, (position, quaternion) in poses.items():
            pub = self.object_pubs.get(name)
            if pub is not None:
                self._publish(pub, conversions.arrays_to_pose(position, quaternion, stamp, 'base'))

    # -- ROS callbacks (executor threads) -------------------------------------------------------
    def on_twist(self, msg):
        twist = conversions.twist_to_array(msg)
        if msg.header.frame_id not in ('', 'base'):
            self.get_logger().warn(f'/cmd_twist in frame {msg.header.frame_id!r} ignored: only "base"',
                                   throttle_duration_sec=1.0)
            return
        if not np.all(np.isfinite(twist)):
            self.get_logger().warn('/cmd_twist with non-finite values ignored', throttle_duration_sec=1.0)
            return
        for part, limit in ((slice(0, 3), self.p['twist.max_linear_speed']),
                            (slice(3, 6), self.p['twist.max_angular_speed'])):
            norm = np.linalg.norm(twist[part])
            if norm > limit:
                twist[part] *= limit / norm
                self.get_logger().warn(f'/cmd_twist speed {norm:.3f} scaled down to {limit}',
                                       throttle_duration_sec=1.0)
        reason = self.loop.command_twist(twist)
        if reason:
            self.get_logger().warn(reason, throttle_duration_sec=1.0)

    def on_external_wrench(self, msg):
        wrench = conversions.wrench_to_array(msg)
        if msg.header.frame_id not in ('', 'base') or not np.all(np.isfinite(wrench)):
            self.get_logger().warn('/sim/external_wrench ignored: it must be finite and in frame "base"',
                                   throttle_duration_sec=1.0)
            return
        self.loop.set_external_wrench(wrench)

    def execute(self, goal_handle):
        result = ExecuteTrajectory.Result()
        job = None
        try:
            job = self._start(goal_handle.request.trajectory)
        except (TrajectoryError, ValueError, RuntimeError) as exc:
            result.success, result.message = False, f'trajectory rejected: {exc}'
        if job is None:
            self.get_logger().warn(result.message)
            self._while_up(goal_handle.abort)
            return result
        period = 1.0 / self.p['feedback_rate']
        feedback = ExecuteTrajectory.Feedback()
        while not job.done.wait(period):
            if goal_handle.is_cancel_requested:
                self.loop.cancel(job)
            feedback.progress, feedback.time_from_start, feedback.tracking_error = job.feedback()
            self._while_up(goal_handle.publish_feedback, feedback)
        t, q, qd = job.executed()
        result.executed = conversions.arrays_to_joint_trajectory(t, q, qd)
        if job.start_time is not None:
            # The backend clock of the first sample, so that consecutive executions (e.g. with a
            # gripper action between them) can be placed on one time line by the caller.
            start = conversions.seconds_to_duration(job.start_time)
            result.executed.header.stamp.sec, result.executed.header.stamp.nanosec = start.sec, start.nanosec
        result.max_tracking_error = float(job.max_tracking_error)
        result.message = job.message
        result.success = job.status == 'succeeded'
        if job.status == 'succeeded':
            self._while_up(goal_handle.succeed)
        elif job.status == 'canceled' and goal_handle.is_cancel_requested:
            self._while_up(goal_handle.canceled)
        else:
            self._while_up(goal_handle.abort)
        if self.context.ok():
            self.get_logger().info(f'trajectory {job.status}: {job.message}')
        return result

    def _while_up(self, function, *args):
        """Call an action-server function; after SIGINT (context gone) its failure is expected."""
        try:
            function(*args)
        except Exception:  # noqa: BLE001 rclpy raises RCLError once the context is shut down
            if self.context.ok():
                raise

    def _start(self, msg):
        t, q, qd, qdd = conversions.joint_trajectory_to_arrays(msg)
        state = self.loop.state
        if state is None:
            raise RuntimeError(f'no robot state yet ({self.loop.fault})')
        checked = check_trajectory(msg.joint_names, t, q, qd, qdd, current_q=state.q,
                                   start_tolerance=self.get_parameter('start_tolerance').value)
        job = TrajectoryJob(checked)
        reason = self.loop.submit(job)
        if reason:
            raise RuntimeError(reason)
        return job

    @staticmethod
    def _trigger(response, action, done, failed):
        """Answer a Trigger request by running ``action()`` (a control-loop request)."""
        try:
            action()
            response.success, response.message = True, done
        except (RuntimeError, TimeoutError) as exc:
            response.success, response.message = False, f'{failed}: {exc}'
        return response

    def on_stop(self, request, response):
        return self._trigger(response, self.loop.stop, 'stopped', 'stop not confirmed')

    def on_set_gripper(self, request, response):
        position = request.position
        if not math.isfinite(position) or not 0.0 <= position <= 1.0:
            response.success = False
            response.message = f'position must be in [0, 1] (0 closed, 1 open), got {position}'
            return response
        try:
            self.loop.set_gripper(position)
            response.success, response.message = True, f'gripper moving to {position:.3f}'
        except (RuntimeError, ValueError, OSError) as exc:
            response.success, response.message = False, f'gripper: {exc}'
        return response

    def on_reset_sim(self, request, response):
        return self._trigger(response, self.loop.reset_sim, 'cell reset: arm at home, peg in B, gripper open',
                             'reset_sim failed')

    def on_zero_ft(self, request, response):
        return self._trigger(response, lambda: self.loop.call(lambda backend: backend.zero_ft_sensor()),
                             'F/T sensor zeroed', 'zero_ft_sensor failed')

    def on_parameters(self, params):
        for param in params:
            if param.name == 'sim.real_time':
                if not isinstance(param.value, bool):
                    return SetParametersResult(successful=False, reason='sim.real_time must be a bool')
                if self.is_sim:
                    value = param.value
                    try:
                        self.loop.call(lambda backend, v=value: backend.set_real_time(v))
                    except (RuntimeError, TimeoutError) as exc:
                        return SetParametersResult(successful=False, reason=f'sim.real_time not applied: {exc}')
                self.p['sim.real_time'] = param.value
            elif param.name == 'twist.acceleration':
                if not isinstance(param.value, float) or not param.value > 0:
                    return SetParametersResult(successful=False, reason='twist.acceleration must be > 0 [m/s^2]')
                self.loop.options.twist_acceleration = param.value
            elif param.name == 'start_tolerance':
                if not isinstance(param.value, float) or not param.value >= 0:
                    return SetParametersResult(successful=False, reason='start_tolerance must be >= 0 [rad]')
        return SetParametersResult(successful=True)

    def shutdown(self):
        self.commands.shutdown()
        self.loop.shutdown()


def main(args=None):
    # The control thread shares the GIL with the executor threads: hand it over every 0.5 ms
    # instead of 5 ms, so a long callback (a 5000-point action result) delays a 2 ms cycle less.
    sys.setswitchinterval(0.0005)
    return spin_node(DriverNode, args, threads=4)


if __name__ == '__main__':
    main()
