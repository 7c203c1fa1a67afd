"""Streaming a validated trajectory to servoJ one control period at a time.

The driver's control loop asks for the next setpoint each period and reports the measured
joint positions back; the streamer keeps the time, the progress and the tracking error
(measured vs. the setpoint for the same instant).

Speed scaling, as UR's scaled_joint_trajectory_controller does it: each period the trajectory
time advances by ``period x scaling`` (the speed slider times the controller's own scaling,
0 ... 1), so a slowed-down robot is sent a slowed-down trajectory instead of falling behind it;
nothing is dropped, the execution just takes longer.

A trajectory may start up to the start tolerance away from where the arm is: that offset is
faded out over ``blend_time`` with the minimum-jerk profile ``1 - (10 s^3 - 15 s^4 + 6 s^5)``
instead of being jumped (servoJ would try to close it in one period); its velocity and
acceleration are zero at both ends, so the fade adds no acceleration step.
"""
import numpy as np

from skillblend_driver import minimum_jerk
from skillblend_driver.interpolation import JointInterpolator


class TrajectoryStreamer:
    """Setpoints of a trajectory at the control period.

    Parameters
    ----------
    trajectory : skillblend_driver.trajectory_check.CheckedTrajectory
    start_q : ndarray, shape (6,)
        Measured joint positions [rad] when streaming starts.
    period : float
        Control period [s].
    blend_time : float
        Time over which a start offset is faded out [s] (at most the duration).
    """

    def __init__(self, trajectory, start_q, period, blend_time=0.5):
        self.interpolator = JointInterpolator(trajectory.t, trajectory.q, trajectory.qd, trajectory.qdd,
                                              start_q=start_q)
        self.period = float(period)
        self.offset = np.asarray(start_q, dtype=float) - self.interpolator(0.0)[0]
        self.blend_time = min(float(blend_time), self.interpolator.duration)
        self.steps = 0
        self._time = 0.0
        self.tracking_error = 0.0
        self.max_tracking_error = 0.0

    @property
    def time(self):
        """Trajectory time of the last setpoint handed out [s] (advances by period x scaling)."""
        return self._time

    @property
    def duration(self):
        """Trajectory duration [s]."""
        return self.interpolator.duration

    @property
    def progress(self):
        """0 ... 1."""
        if self.duration <= 0:
            return 1.0
        return float(min(1.0, self.time / self.duration))

    @property
    def done(self):
        """True once the setpoint of the last point has been handed out and measured once."""
        return self.time >= self.duration + self.period - 1e-9

    def measure(self, q):
        """Record the measured positions ``q`` [rad], shape (6,), at the current time.

        Returns
        -------
        error : float
            Max over joints of |setpoint - measured| [rad] at this instant.
        """
        desired = self.setpoint(self.time)
        self.tracking_error = float(np.max(np.abs(desired - np.asarray(q, dtype=float))))
        self.max_tracking_error = max(self.max_tracking_error, self.tracking_error)
        return self.tracking_error

    def next_setpoint(self, scaling=1.0):
        """Advance one period at ``scaling`` (0 ... 1); the setpoint positions [rad], shape (6,).

        Parameters
        ----------
        scaling : float
            Fraction of the period the trajectory time advances by (UR speed scaling).
        """
        self.steps += 1
        self._time = min(self._time + self.period * float(np.clip(scaling, 0.0, 1.0)),
                         self.duration + self.period)
        return self.setpoint(self.time)

    def setpoint(self, time):
        """Commanded positions [rad], shape (6,) (or (m, 6) for an array of times), offset faded out."""
        time = np.asarray(time, dtype=float)
        q, _ = self.interpolator(np.minimum(time, self.duration))
        if self.blend_time > 0:
            s = np.clip(time / self.blend_time, 0.0, 1.0)
            fade = 1.0 - minimum_jerk.profile(s)[0]
            q = q + np.multiply.outer(fade, self.offset)
        return q

    def planned_path(self):
        """Setpoints [rad], shape (m, 6), at every period from t = 0 to the end, at full speed."""
        n = int(np.ceil(self.duration / self.period - 1e-9))
        return self.setpoint(np.arange(n + 1) * self.period)
