"""Robotiq 2F-85 on a UR arm through the Robotiq URCap's ASCII socket server (port 63352).

Protocol: one command per line, ``SET <VAR> <n>`` answered by ``ack``, ``GET <VAR>`` answered by
``<VAR> <n>``. Variables: ACT (activate), GTO (go to), POS (0 open ... 255 closed), SPE, FOR
(0 ... 255), STA (3 = activated), OBJ (1 or 2 = object detected while moving or at rest).
Every exchange has a timeout, so an unanswering gripper gives a clear error instead of a hang.
"""
import socket
import time

PORT = 63352


def position_to_register(position):
    """Opening 0 (closed) ... 1 (open) -> POS register 255 ... 0."""
    if not 0.0 <= position <= 1.0:
        raise ValueError(f'gripper position must be in [0, 1] (0 closed, 1 open), got {position}')
    return int(round((1.0 - position) * 255))


def register_to_position(value):
    """POS register 0 ... 255 -> opening 1 (open) ... 0 (closed)."""
    return 1.0 - min(max(int(value), 0), 255) / 255.0


class RobotiqGripper:
    """Client of the URCap gripper server.

    Parameters
    ----------
    host : str
        The robot controller's address (the URCap server runs there).
    port : int
        63352 on a real controller.
    timeout : float
        Per-exchange timeout [s] (connect, each command).
    speed, force : int
        0 ... 255 register values used for moves.
    """

    def __init__(self, host, port=PORT, timeout=1.0, speed=255, force=100):
        self.host, self.port, self.timeout = host, int(port), float(timeout)
        self.speed, self.force = int(speed), int(force)
        self._sock = None
        self._buffer = b''

    @property
    def connected(self):
        return self._sock is not None

    def connect(self):
        """Open the socket; raise ConnectionError with the address on failure or timeout."""
        try:
            self._sock = socket.create_connection((self.host, self.port), timeout=self.timeout)
        except OSError as exc:
            raise ConnectionError(f'Robotiq gripper server at {self.host}:{self.port} unreachable '
                                  f'within {self.timeout} s: {exc}') from exc
        self._sock.settimeout(self.timeout)
        self._buffer = b''

    def disconnect(self):
        if self._sock is not None:
            try:
                self._sock.close()
            finally:
                self._sock = None

    def _exchange(self, command):
        if self._sock is None:
            raise ConnectionError('Robotiq gripper is not connected')
        try:
            self._sock.sendall(command.encode('ascii') + b'\n')
            while b'\n' not in self._buffer:
                chunk = self._sock.recv(1024)
                if not chunk:
                    self.disconnect()
                    raise ConnectionError(f'Robotiq gripper at {self.host}:{self.port} closed the connection')
                self._buffer += chunk
        except TimeoutError as exc:
            raise TimeoutError(f'Robotiq gripper at {self.host}:{self.port} did not answer {command!r} '
                               f'within {self.timeout} s') from exc
        line, self._buffer = self._buffer.split(b'\n', 1)
        return line.decode('ascii', errors='replace').strip()

    def set(self, variable, value):
        """``SET <variable> <value>``; raise RuntimeError unless the answer is ``ack``."""
        answer = self._exchange(f'SET {variable} {int(value)}')
        if answer != 'ack':
            raise RuntimeError(f'Robotiq gripper refused SET {variable} {value}: answered {answer!r}')

    def get(self, variable):
        """``GET <variable>`` -> int; raise RuntimeError on a malformed answer."""
        answer = self._exchange(f'GET {variable}')
        parts = answer.split()
        if len(parts) != 2 or parts[0] != variable or not parts[1].lstrip('-').isdigit():
            raise RuntimeError(f'Robotiq gripper answered {answer!r} to GET {variable}')
        return int(parts[1])

    def activate(self, timeout=5.0):
        """Reset and activate (ACT 0 then 1), then wait until STA reports 3 (activated)."""
        if self.get('STA') == 3:
            return
        self.set('ACT', 0)
        self.set('ACT', 1)
        deadline = time.monotonic() + timeout
        while self.get('STA') != 3:
            if time.monotonic() > deadline:
                raise TimeoutError(f'Robotiq gripper did not finish activating within {timeout} s')
            time.sleep(0.05)

    def move(self, position):
        """Start a move to opening ``position`` (0 closed ... 1 open); returns at once."""
        register = position_to_register(position)
        self.set('SPE', self.speed)
        self.set('FOR', self.force)
        self.set('POS', register)
        self.set('GTO', 1)

    def position(self):
        """Current opening, 0 closed ... 1 open."""
        return register_to_position(self.get('POS'))

    def object_detected(self):
        """True when the fingers stopped on an object (OBJ 1 opening or 2 closing)."""
        return self.get('OBJ') in (1, 2)
