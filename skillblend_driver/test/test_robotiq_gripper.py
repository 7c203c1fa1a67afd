"""Robotiq URCap socket client against a fake gripper server on 127.0.0.1 speaking the protocol.

The fake's timing is its own logic (answers withheld until the next line, activation finishing
after a number of status reads, a connection dropped on a given command), never wall-clock windows.
"""
import select
import socket
import threading

import pytest

from skillblend_driver.robotiq_gripper import (
    GripperStatus,
    RobotiqGripper,
    fault_text,
    position_to_register,
    register_to_position,
)


class FakeGripperServer:
    """One connection at a time on loopback; registers as the 2F-85 reports them.

    Parameters
    ----------
    activation_reads : int
        After ``SET ACT 1``, STA reads 1 (activating) this many times, then 3.
    object_at : int or None
        POS register where a closing move meets an object (stops there, OBJ 2).
    """

    def __init__(self, activation_reads=2, object_at=None, port=0):
        self.registers = {'ACT': 0, 'ATR': 0, 'GTO': 0, 'POS': 0, 'PRE': 0, 'SPE': 0, 'FOR': 0,
                          'STA': 0, 'OBJ': 0, 'FLT': 0}
        self.activation_reads = activation_reads
        self._activating = None
        self.object_at = object_at
        self.log = []              # (connection number, line)
        self.connections = 0
        self.withhold = set()      # commands whose answer is sent only when the next line arrives
        self.drop_on = set()       # commands on which the connection is closed without an answer
        self.unasked = b''         # bytes sent together with (before) the answer to the next command
        self.conn = None
        self.server = socket.socket()
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.server.bind(('127.0.0.1', port))
        self.server.listen(4)
        self.port = self.server.getsockname()[1]
        self._stop = False
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def close(self):
        self._stop = True
        self.server.close()

    def _serve(self):
        while not self._stop:
            try:
                conn, _ = self.server.accept()
            except OSError:
                return
            self.connections += 1
            self.conn = conn
            with conn:
                self._handle(conn, self.connections)

    def _handle(self, conn, number):
        buffer, late = b'', None
        while True:
            try:
                data = conn.recv(1024)
            except OSError:
                return
            if not data:
                return
            buffer += data
            while b'\n' in buffer:
                raw, buffer = buffer.split(b'\n', 1)
                line = raw.decode()
                self.log.append((number, line))
                if line in self.drop_on:
                    self.drop_on.discard(line)
                    return
                answer = self._answer(line.split()) + b'\n'
                out = (late or b'') + self.unasked
                late, self.unasked = None, b''
                if line in self.withhold:
                    self.withhold.discard(line)
                    late = answer
                else:
                    out += answer
                if out:
                    conn.sendall(out)

    def _answer(self, words):
        r = self.registers
        if words[0] == 'SET' and words[1] in r:
            value = int(words[2])
            if words[1] != 'POS':  # SET POS is the request (read back as PRE); GET POS is measured
                r[words[1]] = value
            if words[1] == 'ACT':
                if value:
                    r['STA'], self._activating = 1, self.activation_reads
                else:
                    r['STA'], r['GTO'], self._activating = 0, 0, None
            elif words[1] == 'POS':
                r['PRE'] = value
            elif words[1] == 'GTO' and value:
                if r['STA'] != 3:
                    r['FLT'] = 0x07
                else:
                    closing = r['PRE'] > r['POS']
                    if closing and self.object_at is not None and r['POS'] < self.object_at < r['PRE']:
                        r['POS'], r['OBJ'] = self.object_at, 2
                    else:
                        r['POS'], r['OBJ'] = r['PRE'], 3
            return b'ack'
        if words[0] == 'GET' and words[1] in r:
            if words[1] == 'STA' and self._activating is not None:
                if self._activating == 0:
                    r['STA'], self._activating = 3, None
                else:
                    self._activating -= 1
            value = r[words[1]]
            return (f'FLT {value:02X}' if words[1] == 'FLT' else f'{words[1]} {value}').encode()
        return b'?'

    def push(self, data):
        """Send ``data`` on the open connection now, unasked."""
        self.conn.sendall(data)

    def lines(self, connection=None):
        return [line for n, line in self.log if connection is None or n == connection]


@pytest.fixture
def server():
    s = FakeGripperServer()
    yield s
    s.close()


def connected(server, **kwargs):
    gripper = RobotiqGripper('127.0.0.1', port=server.port, timeout=kwargs.pop('timeout', 1.0), **kwargs)
    gripper.connect()
    return gripper


def test_register_mapping_and_faults():
    assert position_to_register(1.0) == 0
    assert position_to_register(0.0) == 255
    assert register_to_position(255) == 0.0
    with pytest.raises(ValueError, match=r'\[0, 1\]'):
        position_to_register(1.5)
    assert fault_text(0) == ''
    assert fault_text(0x0D).startswith('FLT 0x0D: activation fault')
    assert fault_text(0x42) == 'FLT 0x42: unknown fault code'


def test_activation_resets_with_atr_and_waits_for_the_status(server):
    gripper = connected(server, sleep=lambda s: None)
    gripper.activate()
    lines = server.lines()
    # Robotiq's rq_reset: ACT 0 and ATR 0 until ACT and STA read 0, then ACT 1 and wait for STA 3.
    assert lines[:6] == ['GET STA', 'SET ACT 0', 'SET ATR 0', 'GET ACT', 'GET STA', 'SET ACT 1']
    sta_reads = [line for line in lines[6:] if line == 'GET STA']
    assert len(sta_reads) == server.activation_reads + 1  # activating twice, then 3
    assert server.registers['STA'] == 3 and gripper.status().activated
    # Already active: nothing is sent that would move the fingers.
    before = len(server.log)
    gripper.activate()
    assert server.lines()[before:] == ['GET STA', 'GET ACT']
    gripper.disconnect()


def test_activation_fault_is_reported_with_its_meaning(server):
    server.activation_reads = 10 ** 6
    gripper = connected(server, sleep=lambda s: server.registers.__setitem__('FLT', 0x0D))
    with pytest.raises(RuntimeError, match='activation failed: FLT 0x0D: activation fault'):
        gripper.activate()


def test_activation_timeout_counts_on_the_injected_clock(server):
    server.activation_reads = 10 ** 6
    now = [0.0]
    gripper = connected(server, clock=lambda: now[0], sleep=lambda s: now.__setitem__(0, now[0] + s))
    with pytest.raises(TimeoutError, match='did not finish activating within 0.5 s'):
        gripper.activate(timeout=0.5, poll=0.125)
    # Status reads at 0, 0.125, ..., 0.5 s are inside the deadline; the one at 0.625 s is past it.
    assert server.lines().count('GET FLT') == 6


def test_move_status_measured_position_and_object_detection(server):
    server.object_at = 180
    gripper = connected(server, speed=200, force=50, sleep=lambda s: None)
    gripper.activate()
    gripper.move(0.0)  # close: the fingers stop on the object at 180
    assert server.lines()[-4:] == ['SET SPE 200', 'SET FOR 50', 'SET POS 255', 'SET GTO 1']
    status = gripper.status()
    assert status == GripperStatus(position=pytest.approx(1 - 180 / 255), requested=0.0, object_detected=True,
                                   moving=False, activated=True, fault='')
    assert gripper.object_detected() and gripper.position() == pytest.approx(1 - 180 / 255)
    gripper.move(1.0)  # open: no object that way, at the requested position
    status = gripper.status()
    assert status.position == 1.0 and not status.object_detected
    gripper.disconnect()


def test_fault_from_flt(server):
    gripper = connected(server)
    gripper.move(0.5)  # not activated: the gripper reports FLT 07
    assert gripper.status().fault == 'FLT 0x07: the activation bit must be set before an action'


def test_a_late_answer_is_never_taken_for_the_next_one(server):
    gripper = connected(server, timeout=0.3)
    server.registers['POS'] = 10
    server.withhold.add('GET POS')
    with pytest.raises(TimeoutError, match="did not answer 'GET POS' within 0.3 s"):
        gripper.position()
    server.registers['POS'] = 200
    # The late 'POS 10' would be sent before the next answer on that connection; the client
    # dropped it and asks again on a new one.
    assert gripper.get('POS') == 200
    assert gripper.get('OBJ') == 0
    assert server.connections == 2 and server.lines(2) == ['GET POS', 'GET OBJ']


def test_unasked_bytes_are_drained_not_read_as_an_answer(server):
    gripper = connected(server)
    assert gripper.get('POS') == 0
    server.registers['POS'] = 7
    server.push(b'POS 99\n')   # a stray answer, before the next command is sent
    assert select.select([gripper._sock], [], [], 10.0)[0]  # it has arrived
    assert gripper.get('POS') == 7
    assert server.connections == 1


def test_two_answers_to_one_command_reset_the_stream(server):
    gripper = connected(server)
    server.unasked = b'POS 99\n'   # sent together with the answer to the next command
    server.registers['POS'] = 7
    with pytest.raises(RuntimeError, match="extra data after answering 'GET POS'"):
        gripper.get('POS')
    assert gripper.get('POS') == 7 and server.connections == 2


def test_a_dropped_connection_is_reopened_and_the_command_resent(server):
    gripper = connected(server)
    server.drop_on.add('GET OBJ')
    server.registers['OBJ'] = 2
    assert gripper.object_detected()
    assert server.connections == 2
    assert server.lines(1)[-1] == 'GET OBJ' and server.lines(2) == ['GET OBJ']
    gripper.disconnect()


def test_reconnection_backs_off_on_the_injected_clock():
    server = FakeGripperServer()
    port = server.port
    now = [100.0]
    gripper = RobotiqGripper('127.0.0.1', port=port, timeout=0.5, reconnect_backoff=(0.5, 2.0),
                             clock=lambda: now[0])
    gripper.connect()
    server.drop_on.add('GET POS')
    server.close()
    with pytest.raises(ConnectionError, match='unreachable'):
        gripper.position()      # dropped; the immediate reconnection is refused
    with pytest.raises(ConnectionError, match='next reconnection attempt in 0.50 s'):
        gripper.position()      # inside the backoff: no attempt
    now[0] += 0.5
    with pytest.raises(ConnectionError, match='unreachable'):
        gripper.position()      # attempt, refused: the wait doubles
    now[0] += 0.4
    with pytest.raises(ConnectionError, match='next reconnection attempt in 0.60 s'):
        gripper.position()
    now[0] += 0.6
    with pytest.raises(ConnectionError, match='unreachable'):
        gripper.position()
    now[0] += 2.0               # capped at 2 s
    revived = FakeGripperServer(port=port)
    revived.registers['POS'] = 51
    assert gripper.position() == pytest.approx(0.8)
    revived.close()


def test_disconnected_by_the_user_means_no_reconnection(server):
    gripper = connected(server)
    assert gripper.get('POS') == 0
    gripper.disconnect()
    with pytest.raises(ConnectionError, match='not connected'):
        gripper.position()
    assert server.connections == 1


def test_four_threads_never_cross_answers_or_interleave_a_move(server):
    gripper = connected(server, sleep=lambda s: None)
    gripper.activate()
    errors = []

    def work(k):
        try:
            for i in range(60):
                gripper.move((k * 60 + i) % 256 / 255.0)
                status = gripper.status()
                assert 0.0 <= status.position <= 1.0 and status.fault == ''
        except Exception as exc:  # collected for the assertion below
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    lines = [line for line in server.lines() if line.split()[1] in ('SPE', 'FOR', 'POS', 'GTO')
             and line.startswith('SET')]
    blocks = [lines[i:i + 4] for i in range(0, len(lines), 4)]
    assert len(blocks) == 240
    assert all([b.split()[1] for b in block] == ['SPE', 'FOR', 'POS', 'GTO'] for block in blocks)
    assert server.connections == 1


def test_silent_gripper_times_out(server):
    server.withhold.add('GET POS')
    gripper = connected(server, timeout=0.3)
    with pytest.raises(TimeoutError, match="did not answer 'GET POS' within 0.3 s"):
        gripper.position()
    gripper.disconnect()


def test_no_server_is_a_connection_error():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        port = s.getsockname()[1]  # bound, not listening: connection refused
        with pytest.raises(ConnectionError, match=f'127.0.0.1:{port} unreachable'):
            RobotiqGripper('127.0.0.1', port=port, timeout=0.5).connect()
