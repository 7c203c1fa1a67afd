"""Polling the Robotiq gripper's measured state off the control thread.

One status query is a socket round trip of a few ms, longer than the 2 ms control period, so a
daemon thread asks for it at ``rate`` and the control loop only reads the latest answer.
"""
import dataclasses
import threading


@dataclasses.dataclass
class GripperReading:
    """The gripper's measured state.

    Attributes
    ----------
    position : float
        Measured opening, 0 closed ... 1 open.
    object_detected : bool
        The fingers stopped on an object.
    fault : str
        What is wrong, '' when nothing.
    """

    position: float = 1.0
    object_detected: bool = False
    fault: str = ''


def read_gripper(gripper):
    """One reading of ``gripper``: its ``status()`` when it has one, else position / object_detected."""
    status = getattr(gripper, 'status', None)
    if status is not None:
        s = status()
        return GripperReading(float(s.position), bool(s.object_detected), str(getattr(s, 'fault', '') or ''))
    return GripperReading(float(gripper.position()), bool(gripper.object_detected()), '')


class GripperPoller:
    """Reads ``gripper`` at ``rate`` [Hz] in a daemon thread; :attr:`latest` is the last reading."""

    def __init__(self, gripper, rate=10.0):
        self.gripper = gripper
        self.period = 1.0 / float(rate)
        self.latest = GripperReading()
        self._stop = threading.Event()
        self._thread = None

    def start(self):
        """Start polling the gripper status in a background thread."""
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name='gripper status', daemon=True)
        self._thread.start()

    def stop(self):
        """Stop polling and join the thread."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None

    def _run(self):
        while not self._stop.wait(self.period):
            try:
                self.latest = read_gripper(self.gripper)
            except (OSError, RuntimeError, TimeoutError) as exc:
                self.latest = dataclasses.replace(self.latest, fault=f'gripper status not read: {exc}')
