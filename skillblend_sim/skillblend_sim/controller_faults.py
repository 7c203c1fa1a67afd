"""The simulated UR controller's status and faults, as the real controller reports them.

Modes are UR's (``skillblend_driver.robot_status``). Faults are raised or cleared from any
thread (a ROS service, a test) and take effect at the next simulation step, as on the real
controller, which stops the arm on its own whatever the driver does:

- ``protective_stop``: safety mode PROTECTIVE_STOP, the control script stops (ur_rtde's
  script ends with it; ``reuploadScript`` starts it again). Also raised by the backend on an
  excessive contact force. Cleared = the pendant's "unlock protective stop".
- ``emergency_stop``: safety mode ROBOT_EMERGENCY_STOP, robot mode POWER_OFF, script stopped.
  Cleared = button released, powered on and brakes released (RUNNING again).
- ``program_stopped``: the script stops (someone pressed stop on the pendant). Clearing is
  the driver's restart of the script.
- ``connection_lost``: the network is gone: the backend reports ``connected = False``, the
  RTDE watchdog stops the script. Cleared = the network is back; the driver reconnects.
"""
import threading

from skillblend_driver import robot_status

FAULTS = ('protective_stop', 'emergency_stop', 'program_stopped', 'connection_lost')


class ControllerFaults:
    """Robot mode, safety mode, script and link state of the simulated controller."""

    def __init__(self):
        self._lock = threading.Lock()
        self._requests = []
        self.reset()

    def reset(self):
        """Everything nominal: RUNNING, NORMAL, script running, network up."""
        self.robot_mode = robot_status.ROBOT_MODE_RUNNING
        self.safety_mode = robot_status.SAFETY_NORMAL
        self.program_running = True
        self.link_up = True
        #: why the last stop happened, for the log
        self.reason = ''

    @property
    def can_move(self):
        """The controller executes motion commands now."""
        return (self.link_up and self.program_running and self.robot_mode == robot_status.ROBOT_MODE_RUNNING
                and self.safety_mode in robot_status.MOVING_SAFETY_MODES)

    def request(self, fault, active, reason=''):
        """Raise (``active``) or clear ``fault`` at the next step; return an Event set when applied.

        The Event's ``sim_time`` [s] is then the simulation time at which it took effect.

        Raises
        ------
        ValueError
            ``fault`` is not one of :data:`FAULTS`.
        """
        if fault not in FAULTS:
            raise ValueError(f'unknown fault {fault!r}; one of {", ".join(FAULTS)}')
        applied = threading.Event()
        with self._lock:
            self._requests.append((fault, bool(active), reason, applied))
        return applied

    def apply_requests(self, sim_time):
        """Apply what was requested since the last step (simulation thread). True if a stop began.

        Each request's Event gets ``sim_time`` [s], the start of the step that applies it.
        """
        with self._lock:
            requests, self._requests = self._requests, []
        stopped = False
        for fault, active, reason, applied in requests:
            stopped |= self.set(fault, active, reason)
            applied.sim_time = float(sim_time)
            applied.set()
        return stopped

    def set(self, fault, active, reason=''):
        """Raise or clear ``fault`` now (simulation thread); True if the arm must stop."""
        if not active:
            if fault == 'protective_stop' and self.safety_mode == robot_status.SAFETY_PROTECTIVE_STOP:
                self.safety_mode = robot_status.SAFETY_NORMAL
            elif fault == 'emergency_stop' and self.safety_mode == robot_status.SAFETY_ROBOT_EMERGENCY_STOP:
                self.safety_mode = robot_status.SAFETY_NORMAL
                self.robot_mode = robot_status.ROBOT_MODE_RUNNING
            elif fault == 'connection_lost':
                self.link_up = True
            return False
        was_moving = self.can_move
        self.reason = reason or fault.replace('_', ' ')
        self.program_running = False
        if fault == 'protective_stop':
            self.safety_mode = robot_status.SAFETY_PROTECTIVE_STOP
        elif fault == 'emergency_stop':
            self.safety_mode = robot_status.SAFETY_ROBOT_EMERGENCY_STOP
            self.robot_mode = 3  # POWER_OFF
        elif fault == 'connection_lost':
            self.link_up = False
        return was_moving

    def restart_script(self):
        """ur_rtde's reuploadScript: the script runs again if the robot can move; True on success."""
        if self.link_up and self.robot_mode == robot_status.ROBOT_MODE_RUNNING \
                and self.safety_mode in robot_status.MOVING_SAFETY_MODES:
            self.program_running = True
        return self.program_running
