"""Robotiq URCap socket client against a fake gripper server on 127.0.0.1 speaking the protocol."""
import socket
import threading
import time

import pytest

from skillblend_driver.robotiq_gripper import RobotiqGripper, position_to_register, register_to_position


class FakeGripperServer:
    """Registers ACT, GTO, POS, SPE, FOR, STA, OBJ; POS follows the target at once when GTO is 1."""

    def __init__(self, silent=False):
        self.registers = {'ACT': 0, 'GTO': 0, 'POS': 0, 'SPE': 0, 'FOR': 0, 'STA': 0, 'OBJ': 0, 'PRE': 0}
        self.log = []
        self.silent = silent
        self.server = socket.socket()
        self.server.bind(('127.0.0.1', 0))
        self.server.listen(1)
        self.port = self.server.getsockname()[1]
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        conn, _ = self.server.accept()
        buffer = b''
        with conn:
            while True:
                data = conn.recv(1024)
                if not data:
                    return
                buffer += data
                while b'\n' in buffer:
                    line, buffer = buffer.split(b'\n', 1)
                    self.log.append(line.decode())
                    if not self.silent:
                        conn.sendall(self._answer(line.decode().split()) + b'\n')

    def _answer(self, words):
        if words[0] == 'SET' and words[1] in self.registers:
            self.registers[words[1]] = int(words[2])
            if words[1] == 'ACT':
                self.registers['STA'] = 3 if int(words[2]) else 0
            if words[1] == 'GTO' and int(words[2]):
                self.registers['POS'] = self.registers['PRE']
            if words[1] == 'POS':
                self.registers['PRE'] = int(words[2])
            return b'ack'
        if words[0] == 'GET' and words[1] in self.registers:
            return f'{words[1]} {self.registers[words[1]]}'.encode()
        return b'?'


def test_register_mapping():
    assert position_to_register(1.0) == 0
    assert position_to_register(0.0) == 255
    assert register_to_position(255) == 0.0
    with pytest.raises(ValueError, match=r'\[0, 1\]'):
        position_to_register(1.5)


def test_activate_move_and_read_back():
    server = FakeGripperServer()
    gripper = RobotiqGripper('127.0.0.1', port=server.port, timeout=1.0, speed=200, force=50)
    gripper.connect()
    gripper.activate()
    assert server.log[:3] == ['GET STA', 'SET ACT 0', 'SET ACT 1']
    gripper.move(0.0)  # close
    assert server.log[-4:] == ['SET SPE 200', 'SET FOR 50', 'SET POS 255', 'SET GTO 1']
    assert gripper.position() == 0.0
    gripper.move(0.6)
    assert server.registers['POS'] == 102
    assert gripper.position() == pytest.approx(0.6, abs=1 / 255)
    assert not gripper.object_detected()
    gripper.disconnect()


def test_silent_gripper_times_out():
    server = FakeGripperServer(silent=True)
    gripper = RobotiqGripper('127.0.0.1', port=server.port, timeout=0.3)
    gripper.connect()
    t0 = time.monotonic()
    with pytest.raises(TimeoutError, match="did not answer 'GET POS' within 0.3 s"):
        gripper.position()
    assert time.monotonic() - t0 < 1.0
    gripper.disconnect()


def test_no_server_is_a_connection_error():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        port = s.getsockname()[1]  # bound, not listening: connection refused
        with pytest.raises(ConnectionError, match=f'127.0.0.1:{port} unreachable'):
            RobotiqGripper('127.0.0.1', port=port, timeout=0.5).connect()
