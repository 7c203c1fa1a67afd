"""RtdeBackend against a test double at the ur_rtde boundary, and the real connection failures.

The double has the method names and signatures of ``rtde_control.RTDEControlInterface`` and
``rtde_receive.RTDEReceiveInterface`` (checked against the installed ur_rtde below). The
connection-failure tests use the real ur_rtde constructor and real sockets, loopback only.
"""
import inspect
import random
import re
import socket
import struct
import threading
import time

import numpy as np
import pytest

from skillblend_driver import ur5e
from skillblend_driver.rtde_backend import RTDE_PORT, RtdeBackend, construct_with_timeout, probe_rtde, validate_robot_ip


class FakeControl:
    """Records every call; same names and signatures as RTDEControlInterface.

    Behaves as ur_rtde 1.6.5's sendCommand: a motion command returns false while the runtime
    state is not PLAYING (the script stopped, which a protective or emergency stop does) or the
    robot is protective/emergency stopped; ``reuploadScript`` starts the script again (it stops
    again at once while the robot cannot move). ``receive`` is the FakeReceive of the same robot.
    """

    def __init__(self, hostname, frequency=-1.0, flags=1, ur_cap_port=50002, rt_priority=0):
        self.hostname, self.frequency = hostname, frequency
        self.flags, self.ur_cap_port, self.rt_priority = flags, ur_cap_port, rt_priority
        self.calls = []
        self.connected = True
        self.program_running = True
        self.receive = None
        self.follow = True  # servoJ moves the robot (FakeReceive.q) to its target

    def _record(self, name, *args):
        self.calls.append((name, args))
        return True

    def _robot_can_move(self):
        r = self.receive
        return r is None or (not r.protective and r.safety_mode in (1, 2) and r.robot_mode == 7)

    def _motion(self, name, *args):
        self.calls.append((name, args))
        if not self._robot_can_move():
            self.program_running = False
        return self.program_running

    def servoJ(self, q, speed, acceleration, time, lookahead_time, gain):  # noqa: N802 (the ur_rtde names)
        accepted = self._motion('servoJ', list(q), speed, acceleration, time, lookahead_time, gain)
        if accepted and self.follow and self.receive is not None:
            self.receive.q = list(q)  # a perfect servo
        return accepted

    def speedL(self, xd, acceleration=0.25, time=0.0):  # noqa: N802 (the ur_rtde names)
        return self._motion('speedL', list(xd), acceleration, time)

    def isProgramRunning(self):  # noqa: N802 (the ur_rtde names)
        if not self._robot_can_move():
            self.program_running = False  # a safety stop ends the script
        return self.program_running

    def reuploadScript(self):  # noqa: N802 (the ur_rtde names)
        self._record('reuploadScript')
        self.program_running = self._robot_can_move()
        return True

    def setTcp(self, tcp_offset):  # noqa: N802 (the ur_rtde names)
        return self._record('setTcp', list(tcp_offset))

    def servoStop(self, a=10.0):  # noqa: N802 (the ur_rtde names)
        return self._record('servoStop', a)

    def speedStop(self, a=10.0):  # noqa: N802 (the ur_rtde names)
        return self._record('speedStop', a)

    def initPeriod(self):  # noqa: N802 (the ur_rtde names)
        self._record('initPeriod')
        return time.monotonic()

    def waitPeriod(self, t_cycle_start):  # noqa: N802 (the ur_rtde names)
        self._record('waitPeriod', t_cycle_start)

    def zeroFtSensor(self):  # noqa: N802 (the ur_rtde names)
        return self._record('zeroFtSensor')

    def setWatchdog(self, min_frequency=10.0):  # noqa: N802 (the ur_rtde names)
        return self._record('setWatchdog', min_frequency)

    def kickWatchdog(self):  # noqa: N802 (the ur_rtde names)
        return self._record('kickWatchdog')

    def setPayload(self, mass, cog):  # noqa: N802 (the ur_rtde names)
        return self._record('setPayload', mass, list(cog))

    def isConnected(self):  # noqa: N802 (the ur_rtde names)
        return self.connected

    def reconnect(self):
        self.connected = True
        return self._record('reconnect')

    def disconnect(self):
        self.connected = False
        self._record('disconnect')

    def stopScript(self):  # noqa: N802 (the ur_rtde names)
        self._record('stopScript')

    def names(self):
        return [c[0] for c in self.calls]


class FakeReceive:
    """A still robot at HOME; same names and signatures as RTDEReceiveInterface."""

    def __init__(self, hostname, frequency=-1.0, variables=(), verbose=False, use_upper_range_registers=False,
                 rt_priority=0):
        self.hostname = hostname
        self.q = ur5e.HOME.tolist()
        self.tcp_pose = [0.1, -0.2, 0.3, 0.0, 0.0, np.pi / 2]
        self.force = [1.0, 2.0, 3.0, 0.1, 0.2, 0.3]
        self.protective = False
        self.safety_mode = 1
        self.robot_mode = 7
        self.speed_scaling = 1.0
        self.target_speed_fraction = 1.0
        self.connected = True

    def getRobotMode(self):  # noqa: N802 (the ur_rtde names)
        return self.robot_mode

    def getSpeedScaling(self):  # noqa: N802 (the ur_rtde names)
        return self.speed_scaling

    def getTargetSpeedFraction(self):  # noqa: N802 (the ur_rtde names)
        return self.target_speed_fraction

    def getActualQ(self):  # noqa: N802 (the ur_rtde names)
        return list(self.q)

    def getActualQd(self):  # noqa: N802 (the ur_rtde names)
        return [0.0] * 6

    def getActualTCPPose(self):  # noqa: N802 (the ur_rtde names)
        return list(self.tcp_pose)

    def getActualTCPForce(self):  # noqa: N802 (the ur_rtde names)
        return list(self.force)

    def isProtectiveStopped(self):  # noqa: N802 (the ur_rtde names)
        return self.protective

    def isEmergencyStopped(self):  # noqa: N802 (the ur_rtde names)
        return False

    def getSafetyMode(self):  # noqa: N802 (the ur_rtde names)
        return self.safety_mode

    def getTimestamp(self):  # noqa: N802 (the ur_rtde names)
        return 12.5

    def isConnected(self):  # noqa: N802 (the ur_rtde names)
        return self.connected

    def reconnect(self):
        self.connected = True
        return True

    def disconnect(self):
        self.connected = False


def _real_arity(cls, name):
    """Number of parameters (without self) in the pybind11 signature line of the real method."""
    doc = getattr(cls, name).__doc__.splitlines()[0]
    inner = doc[doc.index('(') + 1:doc.rindex(')')]
    return len([p for p in re.split(r',\s*(?![^\[]*\])', inner) if p.strip()]) - 1


@pytest.mark.parametrize('fake, module, cls', [(FakeControl, 'rtde_control', 'RTDEControlInterface'),
                                               (FakeReceive, 'rtde_receive', 'RTDEReceiveInterface')])
def test_double_matches_the_real_ur_rtde_api(fake, module, cls):
    real = getattr(pytest.importorskip(module), cls)
    for name, method in inspect.getmembers(fake, inspect.isfunction):
        if name.startswith('_') or name == 'names':
            continue
        assert hasattr(real, name), f'{cls} has no {name}'
        assert len(inspect.signature(method).parameters) - 1 == _real_arity(real, name), name


def make_backend(**kwargs):
    made = {}

    def control(host, frequency):
        made['control'] = FakeControl(host, frequency)
        return made['control']

    def receive(host, frequency):
        made['receive'] = FakeReceive(host, frequency)
        return made['receive']

    backend = RtdeBackend(robot_ip='127.0.0.1', control_factory=control, receive_factory=receive, probe=False,
                          **kwargs)
    backend.connect()
    made['control'].receive = made['receive']
    return backend, made['control'], made['receive']


def test_servo_j_uses_configured_lookahead_gain_and_period():
    backend, control, _ = make_backend(lookahead_time=0.05, gain=800.0)
    q = ur5e.HOME + 0.005  # within one period's reach (pi rad/s x 2 ms = 6.3 mrad)
    backend.servo_j(q)
    name, (sent, _speed, _acc, period, lookahead, gain) = control.calls[-1]
    assert name == 'servoJ'
    np.testing.assert_allclose(sent, q)
    assert (period, lookahead, gain) == (0.002, 0.05, 800.0)


def test_connect_sets_tcp_watchdog_and_payload_and_only_contacts_robot_ip():
    backend, control, receive = make_backend(payload_mass=1.2, payload_cog=(0, 0, 0.05), watchdog_frequency=20.0,
                                             tcp_offset=(0, 0, 0.236, 0, 0, 0))
    assert control.calls[:3] == [('setTcp', ([0.0, 0.0, 0.236, 0.0, 0.0, 0.0],)), ('setWatchdog', (20.0,)),
                                 ('setPayload', (1.2, [0.0, 0.0, 0.05]))]
    assert control.hostname == receive.hostname == '127.0.0.1'
    assert control.frequency == 500.0


def test_wait_period_kicks_watchdog_and_paces_with_init_wait_period():
    backend, control, _ = make_backend()
    backend.read_state()
    for _ in range(3):
        backend.wait_period()
    names = control.names()
    assert names.count('kickWatchdog') == 3
    assert names.count('waitPeriod') == 3
    # Each waitPeriod gets the t_start of the cycle's initPeriod.
    assert names[-3:] == ['kickWatchdog', 'waitPeriod', 'initPeriod']


def test_tcp_pose_rotation_vector_becomes_quaternion_xyzw():
    backend, _, receive = make_backend()
    receive.tcp_pose = [0.1, -0.2, 0.3, 0.0, 0.0, np.pi / 2]
    state = backend.read_state()
    np.testing.assert_allclose(state.tcp_position, [0.1, -0.2, 0.3])
    np.testing.assert_allclose(state.tcp_quaternion, [0, 0, np.sqrt(0.5), np.sqrt(0.5)], atol=1e-12)
    # An axis-angle of 2 rad about (1, 1, 0)/sqrt(2): q = (sin 1 / sqrt 2, sin 1 / sqrt 2, 0, cos 1).
    receive.tcp_pose = [0, 0, 0, np.sqrt(2), np.sqrt(2), 0.0]
    np.testing.assert_allclose(backend.read_state().tcp_quaternion,
                               [np.sin(1) / np.sqrt(2), np.sin(1) / np.sqrt(2), 0, np.cos(1)], atol=1e-12)
    np.testing.assert_allclose(backend.read_state().wrench, receive.force)
    assert backend.read_state().time == 12.5


def test_protective_stop_blocks_commands_until_cleared_and_the_script_reuploaded():
    backend, control, receive = make_backend()
    backend.read_state()
    backend.servo_j(ur5e.HOME)
    receive.protective, receive.safety_mode = True, 3
    state = backend.read_state()
    assert state.protective_stop and state.safety_mode == 3 and not state.program_running
    assert 'protective stop' in state.fault
    n = len(control.calls)
    with pytest.raises(RuntimeError, match='protective'):
        backend.servo_j(ur5e.HOME)
    with pytest.raises(RuntimeError, match='protective'):
        backend.speed_l(np.zeros(6), 0.5)
    backend.stop()
    backend.hold()
    assert 'servoJ' not in control.names()[n:] and 'speedL' not in control.names()[n:]
    receive.protective, receive.safety_mode = False, 1  # cleared on the pendant
    state = backend.read_state()
    assert not state.protective_stop and 'control script is not running' in state.fault
    with pytest.raises(RuntimeError, match='script'):
        backend.servo_j(ur5e.HOME)
    assert backend.restart_script()
    # re-uploaded, then the TCP and the watchdog set again (a new script starts without them)
    assert control.names()[-3:] == ['reuploadScript', 'setTcp', 'setWatchdog']
    assert backend.read_state().fault is None
    backend.servo_j(ur5e.HOME)
    assert control.names()[-1] == 'servoJ'


def test_a_refused_command_raises_command_failed():
    # ur_rtde returns false when the stop happens between the state read and the command.
    from skillblend_driver.robot_interface import CommandRefusedError

    backend, control, receive = make_backend()
    backend.read_state()
    receive.protective = True
    with pytest.raises(CommandRefusedError, match='servoJ returned false'):
        backend.servo_j(ur5e.HOME)
    receive.protective = False
    control.program_running = False
    with pytest.raises(CommandRefusedError, match='speedL returned false'):
        backend.speed_l(np.zeros(6), 0.5)


def test_the_last_guard_refuses_a_setpoint_out_of_reach_in_one_period():
    from skillblend_driver.robot_interface import SetpointError

    backend, control, _ = make_backend()
    backend.read_state()
    step = ur5e.VELOCITY_LIMITS[0] * backend.period
    backend.servo_j(ur5e.HOME + [0.99 * step, 0, 0, 0, 0, 0])
    with pytest.raises(SetpointError, match='shoulder_pan_joint would step'):
        backend.servo_j(ur5e.HOME + [2.01 * step, 0, 0, 0, 0, 0])
    assert control.names().count('servoJ') == 1  # nothing unfollowable was sent


def test_modes_and_speed_scaling_are_reported():
    backend, _, receive = make_backend()
    receive.speed_scaling, receive.target_speed_fraction = 0.8, 0.5
    state = backend.read_state()
    assert state.speed_scaling == pytest.approx(0.4)
    assert (state.robot_mode, state.safety_mode, state.program_running) == (7, 1, True)
    receive.robot_mode = 3  # POWER_OFF
    assert 'POWER_OFF' in backend.read_state().fault


def test_remote_control_off_gives_the_instruction():
    def control(host, frequency):
        raise RuntimeError('ur_rtde: Please enable remote control on the robot!')

    backend = RtdeBackend(robot_ip='127.0.0.1', control_factory=control,
                          receive_factory=lambda host, frequency: FakeReceive(host, frequency), probe=False)
    with pytest.raises(ConnectionError, match='enable remote control on the pendant.*rtde.use_external_control'):
        backend.connect()


def test_rt_priority_0_means_normal_scheduling_to_ur_rtde_too_and_flags_follow_external_control():
    from skillblend_driver import rtde_backend

    assert rtde_backend.ur_rtde_priority(0) == -1  # ur_rtde: 0 = "max priority on an RT kernel"
    assert rtde_backend.ur_rtde_priority(40) == 40
    rtde_control = pytest.importorskip('rtde_control')
    flags = rtde_control.RTDEControlInterface.Flags
    assert rtde_backend.FLAG_USE_EXT_UR_CAP == int(flags.FLAG_USE_EXT_UR_CAP)
    assert rtde_backend.FLAG_UPLOAD_SCRIPT == int(flags.FLAG_UPLOAD_SCRIPT)



def test_connection_loss_blocks_commands_until_reconnected():
    backend, control, receive = make_backend()
    backend.read_state()
    control.connected = False
    state = backend.read_state()
    assert not state.connected
    np.testing.assert_allclose(state.q, ur5e.HOME)  # the last known state
    with pytest.raises(RuntimeError, match='lost'):
        backend.servo_j(ur5e.HOME)
    assert backend.reconnect()
    assert backend.read_state().connected
    backend.servo_j(ur5e.HOME)


def test_mode_switch_stops_the_previous_mode():
    backend, control, _ = make_backend()
    backend.servo_j(ur5e.HOME)
    backend.speed_l([0.01, 0, 0, 0, 0, 0], 0.5)
    assert control.names()[-2:] == ['servoStop', 'speedL']
    backend.stop()
    assert control.names()[-1] == 'speedStop'
    backend.zero_ft_sensor()
    assert control.names()[-1] == 'zeroFtSensor'


@pytest.mark.parametrize('kwargs, match', [({'lookahead_time': 0.01}, 'lookahead_time'),
                                           ({'gain': 5000}, 'gain'),
                                           ({'rt_priority': 120}, 'rt_priority'),
                                           ({'robot_ip': 'http://10.0.0.1:30004'}, 'neither'),
                                           ({'robot_ip': ''}, 'non-empty')])
def test_bad_parameters(kwargs, match):
    args = {'robot_ip': '127.0.0.1', **kwargs}
    with pytest.raises(ValueError, match=match):
        RtdeBackend(**args)


def test_validate_robot_ip_accepts_addresses_and_hostnames():
    assert validate_robot_ip('192.168.1.10') == '192.168.1.10'
    assert validate_robot_ip('ur5e.lab') == 'ur5e.lab'
    assert validate_robot_ip('::1') == '::1'


def _nothing_listens(host, port):
    with socket.socket() as s:
        s.settimeout(0.2)
        return s.connect_ex((host, port)) != 0


def test_real_ur_rtde_constructor_with_nothing_listening_gives_connection_error():
    pytest.importorskip('rtde_control')
    if not _nothing_listens('127.0.0.1', RTDE_PORT):
        pytest.skip('something listens on 127.0.0.1:30004')
    # Without the probe: the real constructor raises RuntimeError, which becomes ConnectionError.
    backend = RtdeBackend(robot_ip='127.0.0.1', connect_timeout=2.0, probe=False)
    with pytest.raises(ConnectionError, match='RTDE receive interface at 127.0.0.1 failed to connect'):
        backend.connect()   # raises at once (nothing listens); a hang would be caught by the test timeout
    # With the probe (the default) it fails before ur_rtde is even constructed.
    with pytest.raises(ConnectionError, match='cannot reach the UR controller RTDE interface at 127.0.0.1:30004'):
        RtdeBackend(robot_ip='127.0.0.1', connect_timeout=2.0).connect()


@pytest.fixture
def silent_server():
    """Accepts on 127.x.y.z:30004 and never answers (a random loopback address per run)."""
    host = f'127.{random.randint(1, 254)}.{random.randint(1, 254)}.{random.randint(2, 254)}'
    server = socket.socket()
    server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    server.bind((host, RTDE_PORT))
    server.listen(8)
    accepted = []
    stop = threading.Event()

    def accept():
        server.settimeout(0.1)
        while not stop.is_set():
            try:
                accepted.append(server.accept()[0])
            except TimeoutError:
                continue

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    yield host, accepted
    stop.set()
    thread.join()
    for c in accepted:
        c.close()
    server.close()


def test_silent_server_times_out_with_connection_error(silent_server, monkeypatch):
    # The timeout is the socket's (connect_timeout), checked here as the value given to the
    # socket; a wall-clock window on a shared machine would only measure its load.
    from skillblend_driver import rtde_backend

    host, accepted = silent_server
    timeouts = []
    real_create = socket.create_connection

    def create_connection(address, timeout=None, *args, **kwargs):
        timeouts.append(timeout)
        return real_create(address, timeout, *args, **kwargs)

    monkeypatch.setattr(rtde_backend.socket, 'create_connection', create_connection)
    backend = RtdeBackend(robot_ip=host, connect_timeout=0.5)
    with pytest.raises(ConnectionError, match=f'{host}:30004 accepted but did not answer.*within 0.5 s'):
        backend.connect()
    assert timeouts == [0.5]
    assert accepted  # it really connected and waited for the answer until the socket timed out


def test_worker_thread_gives_up_and_does_not_hang_the_process(silent_server):
    host, _ = silent_server

    def blocking_connect():  # a constructor that waits forever on the silent server
        s = socket.create_connection((host, RTDE_PORT))
        s.recv(1)

    # The constructor never returns; construct_with_timeout must (a hang ends in the test timeout).
    with pytest.raises(ConnectionError, match='did not connect within connect_timeout = 0.3 s'):
        construct_with_timeout(blocking_connect, 0.3, 'test interface')
    stuck = [t for t in threading.enumerate() if t.name == 'connect test interface']
    assert stuck and all(t.daemon for t in stuck)  # left behind, but cannot keep the process alive


def test_probe_accepts_an_rtde_answer():
    server = socket.socket()
    server.bind(('127.0.0.1', 0))
    server.listen(1)
    port = server.getsockname()[1]

    def answer():
        conn, _ = server.accept()
        request = conn.recv(5)
        assert struct.unpack('>HBH', request) == (5, ord('V'), 2)
        conn.sendall(struct.pack('>HBB', 4, ord('V'), 1))
        conn.close()

    thread = threading.Thread(target=answer, daemon=True)
    thread.start()
    probe_rtde('127.0.0.1', 1.0, port=port)
    thread.join(1.0)
    server.close()


def test_a_stuck_connect_thread_does_not_keep_the_process_alive(silent_server):
    import subprocess
    import sys

    host, _ = silent_server
    code = f'''
import socket
from skillblend_driver.rtde_backend import construct_with_timeout
def stuck():
    socket.create_connection(({host!r}, {RTDE_PORT})).recv(1)
try:
    construct_with_timeout(stuck, 0.3, 'stuck interface')
except ConnectionError as exc:
    print(exc)
'''
    # it exits (run() would raise TimeoutExpired otherwise) although the thread is still blocked
    # in recv; how fast the interpreter starts on a loaded machine is not what is tested
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert 'did not connect within connect_timeout = 0.3 s' in done.stdout


def test_control_interface_failure_releases_the_receive_interface():
    made = {}

    def receive(host, frequency):
        made['receive'] = FakeReceive(host, frequency)
        return made['receive']

    def control(host, frequency):
        raise RuntimeError('RTDE control script not running')

    backend = RtdeBackend(robot_ip='127.0.0.1', control_factory=control, receive_factory=receive, probe=False)
    with pytest.raises(ConnectionError, match='control interface at 127.0.0.1 failed to connect'):
        backend.connect()
    assert not made['receive'].connected and backend.receive is None
    with pytest.raises(RuntimeError, match='not connected'):
        backend.servo_j(ur5e.HOME)


def test_an_interface_finished_after_the_timeout_is_disconnected():
    class Slow:
        disconnected = threading.Event()

        def disconnect(self):
            self.disconnected.set()

    def slow_factory():
        time.sleep(0.3)
        return Slow()

    with pytest.raises(ConnectionError, match='within connect_timeout = 0.05 s'):
        construct_with_timeout(slow_factory, 0.05, 'slow interface')
    assert Slow.disconnected.wait(2.0)  # not left connected behind the caller's back


def test_no_data_yet_counts_as_not_connected():
    backend, _, receive = make_backend()
    receive.q = []  # ur_rtde returns empty vectors before the first package
    state = backend.read_state()
    assert not state.connected
    with pytest.raises(RuntimeError, match='lost'):
        backend.servo_j(ur5e.HOME)


class FakeGripper:
    """The gripper client's contract: ``status()`` with the MEASURED opening, OBJ and fault."""

    def __init__(self):
        import dataclasses

        self.commanded = None
        self.measured = 0.7
        self.object = True
        self._status = dataclasses.make_dataclass('Status', ['position', 'object_detected', 'fault'])

    def connect(self):
        pass

    def activate(self):
        pass

    def disconnect(self):
        pass

    def move(self, position):
        self.commanded = position

    def status(self):
        return self._status(self.measured, self.object, '')


def test_the_state_reports_the_measured_gripper_opening_not_the_commanded_one():
    gripper = FakeGripper()
    backend, _, _ = make_backend(gripper=gripper)
    backend.set_gripper(0.0)  # commanded closed; it stopped on an object at 0.7
    assert gripper.commanded == 0.0
    deadline = time.monotonic() + 5.0
    while backend.read_state().gripper != 0.7 and time.monotonic() < deadline:
        time.sleep(0.02)  # the poller's thread reads it at 10 Hz
    state = backend.read_state()
    assert state.gripper == 0.7 and state.gripper_object and state.gripper_fault == ''
    backend.disconnect()


def test_the_gripper_poller_reports_a_failed_read_as_a_fault():
    from skillblend_driver.gripper_poller import GripperPoller, read_gripper

    class Broken(FakeGripper):
        def status(self):
            raise OSError('connection reset')

    class Old:  # a client without status(): position() and object_detected()
        def position(self):
            return 0.25

        def object_detected(self):
            return False

    assert read_gripper(Old()).position == 0.25
    poller = GripperPoller(Broken(), rate=100.0)
    poller.start()
    deadline = time.monotonic() + 5.0
    while not poller.latest.fault and time.monotonic() < deadline:
        time.sleep(0.01)
    poller.stop()
    assert 'connection reset' in poller.latest.fault
