"""Node ``admittance``: raw F/T -> filtered wrench -> admittance law -> ``/cmd_twist`` (speedL).

Runs once per ``/wrench`` message (the driver's control rate, 500 Hz) while enabled through
``/admittance/enable`` (std_srvs/SetBool). Enabling asks the driver to obey twists
(``/driver/enable_twist``, std_srvs/SetBool) and only then zeroes the F/T bias at the current
pose, resets the compliant frame and starts publishing; if the driver refuses or does not answer,
enabling fails with its reason. Disabling publishes one zero twist, then nothing, and tells the
driver to stop obeying twists. A safety trip (force/torque limit) disables, sends a zero twist,
calls ``/driver/stop`` and closes the driver's twist gate.

The handshake is required by default: the twist gate is the driver's guarantee that only the
teaching path moves the arm. ``control.enable_twist_service: ''`` skips it, for a twist consumer
that has no such gate (then nothing guards ``/cmd_twist`` but that consumer).

A zeroing of the F/T sensor while enabled (``/driver/zero_ft_sensor``) is followed by the filter
(:func:`skillblend_admittance.ft_filter.sensor_was_zeroed`): no phantom force is left.
"""
import threading

import numpy as np
from geometry_msgs.msg import PoseStamped, TwistStamped, WrenchStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from std_srvs.srv import SetBool, Trigger

from skillblend_admittance import admittance
from skillblend_admittance.admittance import AdmittanceParams
from skillblend_admittance.ft_filter import FtFilter, FtFilterParams
from skillblend_driver import conversions
from skillblend_driver.node_main import spin_node

# (parameter, default, description); the group prefix picks the params dataclass.
PARAMETERS = (
    ('admittance.stiffness_p', 10.0, 'K_p [N/m]'),
    ('admittance.damping_p', 25.0, 'D_p [N s/m]'),
    ('admittance.rise_time_p', 1.0, 't_r [s]; M_p = K_p t_r^2 [kg]'),
    ('admittance.stiffness_o', 0.1, 'K_o [N m/rad]'),
    ('admittance.damping_o', 0.5, 'D_o [N m s/rad]'),
    ('admittance.rise_time_o', 0.9, 't_r [s]; M_o = K_o t_r^2 [kg m^2]'),
    ('admittance.use_spring', False, 'spring terms on (false = free hand-guiding)'),
    ('safety.max_linear_speed', 0.25, 'cap on the commanded linear speed [m/s]'),
    ('safety.max_angular_speed', 0.8, 'cap on the commanded angular speed [rad/s]'),
    ('safety.force_limit', 150.0, 'raw force norm that disables admittance and stops [N]'),
    ('safety.torque_limit', 15.0, 'raw torque norm that disables admittance and stops [N m]'),
    ('safety.workspace_min', [-0.9, -0.9, -0.1], 'workspace box lower corner, base frame [m] (flange and tool tip)'),
    ('safety.workspace_max', [0.9, 0.9, 1.0], 'workspace box upper corner, base frame [m] (flange and tool tip)'),
    ('safety.workspace_deceleration', 0.4, 'braking towards the box faces so as to stop at them [m/s^2] '
                                           '(at most the driver\'s twist.acceleration)'),
    ('safety.tcp_offset', [0.0, 0.0, 0.236], 'tool tip in the frame of /tcp_pose [m]: the peg tip, 0.236 m along the '
                                             'flange z; [0, 0, 0] if the driver\'s tcp_offset is already the tip'),
    ('filter.dead_band_force', 2.5, 'dead band d on forces [N]'),
    ('filter.dead_band_torque', 0.05, 'dead band d on torques [N m]'),
    ('filter.log_gain_force', 10.0, 'log law gain k on forces [N]'),
    ('filter.log_scale_force', 10.0, 'log law scale s on forces [N]'),
    ('filter.log_gain_torque', 0.5, 'log law gain k on torques [N m]'),
    ('filter.log_scale_torque', 0.5, 'log law scale s on torques [N m]'),
    ('filter.lowpass_cutoff', 0.0, 'first-order low-pass cutoff [Hz], 0 = off'),
    ('filter.tool_mass', 0.0, 'tool mass for gravity compensation [kg]'),
    ('filter.tool_cog', [0.0, 0.0, 0.0], 'tool centre of gravity in the flange frame [m]'),
    ('control.dt', 0.002, 'integration step per /wrench message [s] (the driver publishes once per control '
                          'period, also in a sim slower than real time); 0 = measured receive intervals'),
    ('control.max_dt', 0.02, 'longest integration step [s] with measured intervals; longer gaps are clamped'),
    ('control.pose_timeout', 0.5, 'enable needs /wrench and /tcp_pose newer than this [s]'),
    ('control.enable_twist_service', '/driver/enable_twist',
     'std_srvs/SetBool the driver obeys /cmd_twist by; \'\' = no handshake (a consumer without a gate)'),
    ('control.enable_twist_timeout', 2.0, 'how long enable waits for that service to appear and answer [s]'),
)


class AdmittanceNode(Node):
    def __init__(self):
        super().__init__('admittance')
        values = {}
        for name, default, description in PARAMETERS:
            self.declare_parameter(name, default, ParameterDescriptor(description=description))
            values[name] = self.get_parameter(name).value
        group = {'admittance': {}, 'safety': {}, 'filter': {}, 'control': {}}
        for name, value in values.items():
            prefix, key = name.split('.', 1)
            group[prefix][key] = value
        self.params = AdmittanceParams(**group['admittance'], **group['safety'])
        self.filter = FtFilter(FtFilterParams(**group['filter']))
        self.max_dt = float(group['control']['max_dt'])
        self.fixed_dt = float(group['control']['dt'])
        self.pose_timeout = float(group['control']['pose_timeout'])
        self.gate_timeout = float(group['control']['enable_twist_timeout'])
        gate = str(group['control']['enable_twist_service'])

        self.state = admittance.reset()
        self.enabled = False
        self.position = None
        self.quaternion = None
        self.pose_time = None
        self.last_raw = None
        self.last_wrench_time = None
        self.last_stamp = None

        self.twist_pub = self.create_publisher(TwistStamped, '/cmd_twist', 10)
        self.filtered_pub = self.create_publisher(WrenchStamped, '/wrench_filtered', 10)
        self.create_subscription(PoseStamped, '/tcp_pose', self.on_pose, 10)
        self.create_subscription(WrenchStamped, '/wrench', self.on_wrench, 10)
        # The enable service waits for the driver's answer: the client has its own callback group
        # (spin_node runs 2 threads). Everything else shares the default, mutually exclusive group,
        # so /wrench is never handled while enable or disable changes the state.
        self.create_service(SetBool, '~/enable', self.on_enable)
        self.stop_client = self.create_client(Trigger, '/driver/stop')
        self.gate_client = (self.create_client(SetBool, gate, callback_group=MutuallyExclusiveCallbackGroup())
                            if gate else None)
        self.zeroings_seen = 0

    def _now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def on_pose(self, msg):
        self.position, self.quaternion = conversions.pose_to_arrays(msg)
        self.pose_time = self._now()

    def _gate(self, on):
        """Ask the driver to obey (``on``) or ignore /cmd_twist; return '' or why it failed."""
        if self.gate_client is None:
            return ''
        name = self.gate_client.srv_name
        if not self.gate_client.wait_for_service(timeout_sec=self.gate_timeout):
            return (f'{name} did not appear within {self.gate_timeout} s (is the driver running? a twist consumer '
                    "without that gate needs control.enable_twist_service:='')")
        done = threading.Event()
        future = self.gate_client.call_async(SetBool.Request(data=bool(on)))
        future.add_done_callback(lambda _: done.set())
        if not done.wait(self.gate_timeout):
            self.gate_client.remove_pending_request(future)
            if on:  # a late "yes" must not leave the gate open with nobody teaching
                self.gate_client.call_async(SetBool.Request(data=False))
            return f'{name} did not answer within {self.gate_timeout} s'
        result = future.result()
        if result is None or not result.success:
            return f'the driver refused ({name}): {result.message if result is not None else "no response"}'
        return ''

    def on_enable(self, request, response):
        if not request.data:
            was = self.enabled
            self._disable()
            failure = self._gate(False)
            response.success = not failure
            response.message = 'admittance disabled' if was else 'admittance was not enabled'
            if failure:
                response.message += f', but the driver did not confirm twists off: {failure}'
            return response
        now = self._now()
        for what, t in (('/wrench', self.last_wrench_time), ('/tcp_pose', self.pose_time)):
            if t is None or now - t > self.pose_timeout:
                response.success = False
                response.message = f'no recent {what} (is the driver running?): admittance not enabled'
                return response
        failure = self._gate(True)
        if failure:
            response.success = False
            response.message = f'admittance not enabled: {failure}'
            self.get_logger().error(response.message)
            return response
        self.filter.zero(self.last_raw, self.quaternion)
        self.state = admittance.reset()
        self.last_stamp = None
        self.enabled = True
        response.success = True
        response.message = 'admittance enabled: F/T bias zeroed'
        self.get_logger().info(response.message)
        return response

    def _disable(self):
        if self.enabled:
            self.twist_pub.publish(conversions.array_to_twist(np.zeros(6), self.get_clock().now().to_msg()))
        self.enabled = False

    def on_wrench(self, msg):
        raw = conversions.wrench_to_array(msg)
        now = self._now()
        self.last_raw = raw
        self.last_wrench_time = now
        if not self.enabled or self.quaternion is None:
            return
        if self.fixed_dt > 0:
            dt = self.fixed_dt
        else:
            dt = self.max_dt if self.last_stamp is None else min(max(now - self.last_stamp, 1e-4), self.max_dt)
        self.last_stamp = now
        filtered = self.filter.apply(raw, self.quaternion, dt)
        if self.filter.sensor_zeroings != self.zeroings_seen:
            self.zeroings_seen = self.filter.sensor_zeroings
            self.get_logger().info('the F/T sensor was zeroed: bias taken again from its reading')
        stamp = msg.header.stamp
        self.filtered_pub.publish(conversions.array_to_wrench(filtered, stamp))
        self.state, twist = admittance.step(self.params, self.state, filtered, raw, self.position,
                                            self.quaternion, dt)
        if self.state.fault:
            self.get_logger().error(f'admittance disabled: {self.state.fault}')
            self._disable()
            if self.stop_client.service_is_ready():
                self.stop_client.call_async(Trigger.Request())
            if self.gate_client is not None and self.gate_client.service_is_ready():
                self.gate_client.call_async(SetBool.Request(data=False))
            return
        self.twist_pub.publish(conversions.array_to_twist(twist, self.get_clock().now().to_msg()))

    def shutdown(self):
        if self.context.ok():
            self._disable()
        self.enabled = False


def main(args=None):
    return spin_node(AdmittanceNode, args, threads=2)


if __name__ == '__main__':
    main()
