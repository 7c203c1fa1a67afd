"""The real UR5e through ur_rtde (``rtde_control`` / ``rtde_receive``).

Connection with a timeout: ur_rtde's constructors block forever on a server that accepts and
never answers, and they hold the GIL while they do (pybind11 ``py::init`` without
``gil_scoped_release``), so a watching thread alone cannot rescue the process. Before
constructing, the RTDE handshake (port 30004) and, for the control interface, the dashboard
banner (port 29999) are probed with plain sockets and ``connect_timeout``; the constructors
then run in a daemon worker thread with the same timeout. Only the configured ``robot_ip`` is
ever contacted.

UR poses come as ``[x, y, z, rx, ry, rz]`` (rotation vector [rad]); they become quaternions
(x, y, z, w) here and nowhere else. The pose is PolyScope's active TCP, which connect sets to
``tcp_offset`` (setTcp), so ``/tcp_pose`` is the configured TCP whatever the pendant had.

Faults, as ur_rtde 1.6.5 reports them: every state carries the robot mode, safety mode, whether
the control script runs (``isProgramRunning``) and the speed scaling (``getSpeedScaling() x
getTargetSpeedFraction()``, as the UR ROS 2 driver combines them); a motion command that
ur_rtde refuses (``servoJ``/``speedL`` return false in protective stop, e-stop or with the
script stopped) raises :class:`CommandRefusedError`; ``restart_script`` re-uploads the script
(``reuploadScript``) once the stop is cleared.

Remote control: on PolyScope 5.6+ ur_rtde's control interface refuses to start in local mode
("Please enable remote control on the robot!"); that becomes a ConnectionError saying what to
do: enable remote control, or use the External Control URCap (``use_external_control``,
ur_rtde's FLAG_USE_EXT_UR_CAP: the pendant program with the URCap node runs the script).
"""
import dataclasses
import ipaddress
import re
import socket
import struct
import threading
import time

import numpy as np
from scipy.spatial.transform import Rotation

from skillblend_driver import robot_status
from skillblend_driver.gripper_poller import GripperPoller
from skillblend_driver.robot_interface import CommandRefusedError, RobotBackend, RobotState, check_setpoint_step

RTDE_PORT = 30004
DASHBOARD_PORT = 29999
#: RTDE_REQUEST_PROTOCOL_VERSION ('V') with protocol version 2.
_RTDE_VERSION_REQUEST = struct.pack('>HBH', 5, ord('V'), 2)
#: ur_rtde RTDEControlInterface flags (rtde_control.RTDEControlInterface.Flags).
FLAG_UPLOAD_SCRIPT = 0x01
FLAG_USE_EXT_UR_CAP = 0x02
#: The External Control URCap's default port.
EXTERNAL_CONTROL_PORT = 50002
REMOTE_CONTROL_HELP = ('the robot is in local control, so ur_rtde may not start its control script: enable remote '
                       'control on the pendant (Settings > System > Remote Control, then switch to Remote at the '
                       'top right), or use the External Control URCap with parameter rtde.use_external_control: '
                       'true (and its program running on the pendant)')
_HOSTNAME = re.compile(r'^(?=.{1,253}$)([A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)(\.[A-Za-z0-9]([A-Za-z0-9-]{0,61}'
                       r'[A-Za-z0-9])?)*$')


def validate_robot_ip(robot_ip):
    """Return ``robot_ip`` if it is an IP address or a hostname; raise ValueError otherwise."""
    if not isinstance(robot_ip, str) or not robot_ip.strip():
        raise ValueError(f'robot_ip must be a non-empty IP address or hostname string, got {robot_ip!r}')
    robot_ip = robot_ip.strip()
    try:
        ipaddress.ip_address(robot_ip)
        return robot_ip
    except ValueError:
        pass
    if not _HOSTNAME.match(robot_ip):
        raise ValueError(f'robot_ip {robot_ip!r} is neither an IP address nor a hostname '
                         '(no ports, schemes or paths)')
    return robot_ip


def _recv_exactly(sock, n):
    data = b''
    while len(data) < n:
        chunk = sock.recv(n - len(data))
        if not chunk:
            raise ConnectionError('connection closed during the handshake')
        data += chunk
    return data


def probe_rtde(host, timeout, port=RTDE_PORT):
    """Check that an RTDE server answers the protocol-version request within ``timeout`` [s].

    Raises
    ------
    ConnectionError
        Nothing listening, no answer in time, or an answer that is not RTDE.
    """
    try:
        with socket.create_connection((host, port), timeout=timeout) as sock:
            sock.settimeout(timeout)
            sock.sendall(_RTDE_VERSION_REQUEST)
            size, kind = struct.unpack('>HB', _recv_exactly(sock, 3))
            _recv_exactly(sock, max(0, size - 3))
    except TimeoutError as exc:
        raise ConnectionError(f'UR controller at {host}:{port} accepted but did not answer the RTDE handshake '
                              f'within {timeout} s') from exc
    except OSError as exc:
        raise ConnectionError(f'cannot reach the UR controller RTDE interface at {host}:{port}: {exc}') from exc
    if kind != ord('V'):
        raise ConnectionError(f'{host}:{port} answered the RTDE handshake with package type {kind}, not an RTDE server')


def probe_dashboard(host, timeout, port=DASHBOARD_PORT):
    """Check that the dashboard server sends its banner line within ``timeout`` [s]."""
    try:
        with socket.create_connection((host, port), timeout=timeout) as sock:
            sock.settimeout(timeout)
            banner = sock.recv(256)
    except TimeoutError as exc:
        raise ConnectionError(f'UR dashboard server at {host}:{port} sent no banner within {timeout} s') from exc
    except OSError as exc:
        raise ConnectionError(f'cannot reach the UR dashboard server at {host}:{port}: {exc}') from exc
    if not banner:
        raise ConnectionError(f'UR dashboard server at {host}:{port} closed the connection at once')


def construct_with_timeout(factory, timeout, what):
    """Run ``factory()`` in a daemon thread; its result, or ConnectionError after ``timeout`` [s].

    ur_rtde raises RuntimeError when nothing answers: that becomes a ConnectionError too. A
    result that arrives after the caller gave up is disconnected, so no interface is orphaned.
    """
    outcome = {'abandoned': False}
    lock = threading.Lock()

    def work():
        try:
            value = factory()
        except BaseException as exc:  # reported to the caller below
            with lock:
                outcome['error'] = exc
            return
        with lock:
            outcome['value'] = value
            orphan = outcome['abandoned']
        if orphan and hasattr(value, 'disconnect'):
            value.disconnect()

    thread = threading.Thread(target=work, name=f'connect {what}', daemon=True)
    thread.start()
    thread.join(timeout)
    with lock:
        # A constructor holding the GIL can make join() report a timeout although it has finished.
        if 'value' in outcome:
            return outcome['value']
        if 'error' not in outcome:
            outcome['abandoned'] = True
            raise ConnectionError(f'{what} did not connect within connect_timeout = {timeout} s')
    raise ConnectionError(f'{what} failed to connect: {outcome["error"]}') from outcome['error']


def ur_rtde_priority(rt_priority):
    """The ``rt_priority`` argument for ur_rtde meaning the same as ours.

    ur_rtde reads 0 as "unset" and then, on a PREEMPT_RT kernel, runs its threads SCHED_FIFO at
    the maximum priority (capped at 90); a negative value leaves them alone. Ours: 0 = normal
    scheduling, 1 ... 99 = that SCHED_FIFO priority.
    """
    return int(rt_priority) if int(rt_priority) > 0 else -1


def _default_factories(rt_priority, use_external_control=False, external_control_port=EXTERNAL_CONTROL_PORT):
    """The real ur_rtde interfaces (see :func:`ur_rtde_priority` for ``rt_priority``)."""
    priority = ur_rtde_priority(rt_priority)
    flags = FLAG_USE_EXT_UR_CAP if use_external_control else FLAG_UPLOAD_SCRIPT

    def control(hostname, frequency):
        import rtde_control

        return rtde_control.RTDEControlInterface(hostname, frequency, flags, external_control_port,
                                                 rt_priority=priority)

    def receive(hostname, frequency):
        import rtde_receive

        return rtde_receive.RTDEReceiveInterface(hostname, frequency, rt_priority=priority)

    return control, receive


class RtdeBackend(RobotBackend):
    """UR e-Series arm over ur_rtde at 500 Hz.

    Parameters
    ----------
    robot_ip : str
        The controller's address; the only address ever contacted.
    lookahead_time : float
        servoJ lookahead [s], 0.03 ... 0.2.
    gain : float
        servoJ proportional gain, 100 ... 2000.
    connect_timeout : float
        [s] for the probes and each constructor.
    frequency : float
        RTDE update frequency [Hz] (500 on e-Series); the control period is its inverse.
    payload_mass : float or None
        [kg]; set with setPayload on connect when given.
    payload_cog : sequence of 3 floats
        Payload centre of gravity from the tool flange [m].
    watchdog_frequency : float
        Minimum kick frequency [Hz] of the robot-side watchdog (setWatchdog); 0 disables it.
    stop_deceleration : float
        ``a`` of servoStop and speedStop [m/s^2] (ur_rtde's default 10): both are ``stopl(a)``
        in ur_rtde's control script, a TCP deceleration, although ur_rtde's docstring says rad/s^2.
    gripper : RobotiqGripper or None
        Connected and activated on connect when given.
    rt_priority : int
        SCHED_FIFO priority (1 ... 99) of ur_rtde's own threads; 0 = normal scheduling (passed
        to ur_rtde as -1, see :func:`ur_rtde_priority`).
    tcp_offset : sequence of 6 floats
        Flange -> TCP [m, rotation vector rad], set with setTcp on connect.
    use_external_control : bool
        Local mode through the External Control URCap (FLAG_USE_EXT_UR_CAP) instead of remote
        control with an uploaded script.
    external_control_port : int
        The URCap's port.
    control_factory, receive_factory : callable(hostname, frequency), optional
        Build the ur_rtde interfaces (defaults: the real ``RTDEControlInterface`` /
        ``RTDEReceiveInterface``); a test double at the ur_rtde boundary goes here.
    probe : bool
        Probe the RTDE and dashboard ports before constructing (see the module docstring).
    """

    def __init__(self, *, robot_ip, lookahead_time=0.1, gain=300.0, connect_timeout=5.0, frequency=500.0,
                 payload_mass=None, payload_cog=(0.0, 0.0, 0.0), watchdog_frequency=10.0, stop_deceleration=10.0,
                 gripper=None, rt_priority=0, control_factory=None, receive_factory=None, probe=True,
                 tcp_offset=(0.0,) * 6, use_external_control=False, external_control_port=EXTERNAL_CONTROL_PORT):
        self.robot_ip = validate_robot_ip(robot_ip)
        if not 0.03 <= lookahead_time <= 0.2:
            raise ValueError(f'rtde.lookahead_time must be in [0.03, 0.2] s, got {lookahead_time}')
        if not 100 <= gain <= 2000:
            raise ValueError(f'rtde.gain must be in [100, 2000], got {gain}')
        if not connect_timeout > 0:
            raise ValueError(f'rtde.connect_timeout must be > 0 s, got {connect_timeout}')
        if not frequency > 0:
            raise ValueError(f'rtde frequency must be > 0 Hz, got {frequency}')
        self.lookahead_time, self.gain = float(lookahead_time), float(gain)
        self.connect_timeout = float(connect_timeout)
        self.frequency = float(frequency)
        self.period = 1.0 / self.frequency
        self.payload_mass = payload_mass
        self.payload_cog = [float(v) for v in payload_cog]
        self.watchdog_frequency = float(watchdog_frequency)
        self.stop_deceleration = float(stop_deceleration)
        self.gripper = gripper
        self._gripper_poller = None if gripper is None else GripperPoller(gripper)
        if not 0 <= int(rt_priority) <= 99:
            raise ValueError(f'rt_priority must be in [0, 99], got {rt_priority}')
        tcp_offset = [float(v) for v in tcp_offset]
        if len(tcp_offset) != 6 or not np.all(np.isfinite(tcp_offset)):
            raise ValueError(f'tcp_offset must be 6 finite numbers [m, rad], got {tcp_offset}')
        self.tcp_offset = tcp_offset
        self.use_external_control = bool(use_external_control)
        default_control, default_receive = _default_factories(int(rt_priority), self.use_external_control,
                                                              int(external_control_port))
        self._control_factory = control_factory or default_control
        self._receive_factory = receive_factory or default_receive
        self._probe = probe
        self.control = None
        self.receive = None
        self._mode = None  # 'servo', 'speed' or None
        self._t_start = None
        self._fault = 'not connected'
        self._connected = False
        self._last_state = None
        self._last_servo = None  # the last servoJ target [rad] while in servo mode

    # -- connection ---------------------------------------------------------------------------
    def connect(self):
        """Probe the controller, then open the ur_rtde interfaces (each within ``connect_timeout``)."""
        host, timeout = self.robot_ip, self.connect_timeout
        if self._probe:
            probe_rtde(host, timeout)
            probe_dashboard(host, timeout)
        self.receive = construct_with_timeout(lambda: self._receive_factory(host, self.frequency), timeout,
                                              f'RTDE receive interface at {host}')
        try:
            self.control = construct_with_timeout(lambda: self._control_factory(host, self.frequency), timeout,
                                                  f'RTDE control interface at {host}')
        except ConnectionError as exc:
            self.receive.disconnect()
            self.receive = None
            if 'remote control' in str(exc).lower():
                raise ConnectionError(f'UR controller at {host}: {REMOTE_CONTROL_HELP}') from exc
            raise
        self._configure()
        if self.payload_mass is not None:
            self.control.setPayload(float(self.payload_mass), self.payload_cog)
        if self.gripper is not None:
            self.gripper.connect()
            self.gripper.activate()
            self._gripper_poller.start()
        self._mode, self._t_start, self._fault, self._connected = None, None, None, True

    def _configure(self):
        """What connect and reconnect set on the controller: the TCP and the watchdog."""
        if not self.control.setTcp(self.tcp_offset):
            raise ConnectionError(f'setTcp({self.tcp_offset}) was refused by the UR controller')
        if self.watchdog_frequency > 0:
            self.control.setWatchdog(self.watchdog_frequency)

    def restart_script(self):
        """Re-upload the control script (reuploadScript) after a stop; True on success."""
        if self.control is None or not self._connected:
            return False
        try:
            if not self.control.reuploadScript():
                return False
            # a new script starts with the installation's TCP and no watchdog: set them again
            self._configure()
            return True
        except (RuntimeError, ConnectionError):
            return False

    def reconnect(self):
        """Reconnect both interfaces after a connection loss; True on success."""
        if self.control is None or self.receive is None:
            try:
                self.connect()
                return True
            except ConnectionError:
                return False
        try:
            if self._probe:
                probe_rtde(self.robot_ip, self.connect_timeout)
            ok = construct_with_timeout(lambda: self.receive.reconnect() and self.control.reconnect(),
                                        self.connect_timeout, f'RTDE reconnect to {self.robot_ip}')
        except ConnectionError:
            return False
        if ok:
            try:
                self._configure()
            except (ConnectionError, RuntimeError):
                return False
        self._mode, self._t_start = None, None
        return bool(ok)

    def disconnect(self):
        """Stop the script and close both ur_rtde interfaces."""
        if self.control is not None:
            try:
                if self.control.isConnected():
                    self.stop()
                    self.control.stopScript()
                self.control.disconnect()
            except RuntimeError:
                pass
            self.control = None
        if self.receive is not None:
            try:
                self.receive.disconnect()
            except RuntimeError:
                pass
            self.receive = None
        if self.gripper is not None:
            self._gripper_poller.stop()
            self.gripper.disconnect()
        self._fault, self._connected = 'not connected', False

    # -- state --------------------------------------------------------------------------------
    def read_state(self):
        """The latest state; ``connected``/``protective_stop`` report faults, which block commands."""
        connected = (self.control is not None and self.receive is not None
                     and self.receive.isConnected() and self.control.isConnected())
        if connected:
            q = np.asarray(self.receive.getActualQ(), dtype=float)
            pose = np.asarray(self.receive.getActualTCPPose(), dtype=float)
            connected = q.shape == (6,) and pose.shape == (6,)  # no data streamed yet: not usable
        self._connected = connected
        if not connected:
            self._fault = f'connection to the UR controller at {self.robot_ip} lost'
            self._mode = None
            last = self._last_state
            if last is None:  # nothing received yet
                zeros = np.zeros(6)
                return RobotState(time=0.0, q=zeros, qd=zeros.copy(), tcp_position=np.zeros(3),
                                  tcp_quaternion=np.array([0.0, 0.0, 0.0, 1.0]), wrench=zeros.copy(),
                                  connected=False)
            return dataclasses.replace(last, qd=np.zeros(6), connected=False)
        safety_mode = int(self.receive.getSafetyMode())
        if safety_mode in robot_status.MOVING_SAFETY_MODES and (self.receive.isProtectiveStopped()
                                                                or self.receive.isEmergencyStopped()):
            # the safety status bits say stopped although the mode does not (yet)
            safety_mode = robot_status.SAFETY_PROTECTIVE_STOP
        state = RobotState(
            time=float(self.receive.getTimestamp()),
            q=q,
            qd=np.asarray(self.receive.getActualQd(), dtype=float),
            tcp_position=pose[:3],
            tcp_quaternion=Rotation.from_rotvec(pose[3:]).as_quat(),
            wrench=np.asarray(self.receive.getActualTCPForce(), dtype=float),
            robot_mode=int(self.receive.getRobotMode()),
            safety_mode=safety_mode,
            program_running=bool(self.control.isProgramRunning()),
            speed_scaling=float(np.clip(self.receive.getSpeedScaling() * self.receive.getTargetSpeedFraction(),
                                        0.0, 1.0)),
            connected=True,
        )
        if self._gripper_poller is not None:  # measured, polled off this thread
            reading = self._gripper_poller.latest
            state.gripper, state.gripper_object, state.gripper_fault = (reading.position, reading.object_detected,
                                                                        reading.fault)
        # Commands resume only once the fault is cleared (on the pendant) and the script runs.
        self._fault = state.fault
        if self._fault is not None:
            self._mode = None
        self._last_state = state
        return state

    @property
    def fault(self):
        """Why commands are blocked now, or None."""
        return self._fault

    def _require_ok(self, command):
        if self._fault is not None:
            raise RuntimeError(f'{command} not sent: {self._fault}')

    # -- commands -----------------------------------------------------------------------------
    def servo_j(self, q):
        """Send servoJ to ``q`` [rad] (6,); raises when the controller refuses it."""
        self._require_ok('servoJ')
        q = np.asarray(q, dtype=float)
        if self._last_state is None:
            self.read_state()
        previous = self._last_servo if self._mode == 'servo' else self._last_state.q
        check_setpoint_step(previous, q, self.period)  # the last guard: nothing unfollowable is sent
        if self._mode == 'speed':
            self.control.speedStop(self.stop_deceleration)
        self._mode = 'servo'
        # speed and acceleration are unused by servoJ in this ur_rtde version (its docstring).
        if not self.control.servoJ([float(v) for v in q], 0.5, 0.5, self.period, self.lookahead_time, self.gain):
            self._mode = None
            raise CommandRefusedError('servoJ returned false: the controller refused it (protective or emergency stop, '
                                'or the control script stopped)')
        self._last_servo = q.copy()

    def speed_l(self, twist, acceleration):
        """Send speedL with ``twist`` [m/s, rad/s] (6,) at ``acceleration`` [m/s^2]."""
        self._require_ok('speedL')
        if self._mode == 'servo':
            self.control.servoStop(self.stop_deceleration)
        self._mode = 'speed'
        if not self.control.speedL([float(v) for v in twist], float(acceleration), 0.0):
            self._mode = None
            raise CommandRefusedError('speedL returned false: the controller refused it (protective or emergency stop, '
                                'or the control script stopped)')

    def hold(self):
        """Leave servo/speed mode once; the controller then holds its position."""
        # Leave servo/speed mode once; the controller then holds its position.
        if self._mode is not None and self._fault is None:
            self.stop()

    def stop(self):
        """Stop with servoStop / speedStop at ``stop_deceleration``."""
        if self.control is None or self._fault is not None:
            self._mode = None
            return
        if self._mode == 'speed':
            self.control.speedStop(self.stop_deceleration)
        else:
            self.control.servoStop(self.stop_deceleration)
        self._mode = None

    def wait_period(self):
        """Wait for the end of the control period (ur_rtde waitPeriod)."""
        if not self._connected:
            time.sleep(self.period)
            self._t_start = None
            return
        if self.watchdog_frequency > 0:
            self.control.kickWatchdog()
        if self._t_start is None:
            self._t_start = self.control.initPeriod()
        self.control.waitPeriod(self._t_start)
        self._t_start = self.control.initPeriod()

    # -- extras -------------------------------------------------------------------------------
    def zero_ft_sensor(self):
        """Zero the F/T sensor (zeroFtSensor)."""
        self._require_ok('zeroFtSensor')
        self.control.zeroFtSensor()

    def set_payload(self, mass, cog=(0.0, 0.0, 0.0)):
        """Payload [kg] and its centre of gravity from the flange [m]."""
        self._require_ok('setPayload')
        self.payload_mass, self.payload_cog = float(mass), [float(v) for v in cog]
        self.control.setPayload(self.payload_mass, self.payload_cog)

    def set_gripper(self, position):
        """Move the Robotiq gripper to ``position`` (0 closed ... 1 open)."""
        if self.gripper is None:
            raise RuntimeError('no Robotiq gripper configured (rtde.gripper.enabled is false)')
        self.gripper.move(position)  # the state reports the measured opening (GripperPoller)
