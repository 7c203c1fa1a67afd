"""Streaming a validated trajectory to servoJ one control period at a time.

The driver's control loop asks for the next setpoint each period and reports the measured
joint positions back; the streamer keeps the time, the progress and the tracking error
(measured vs. the setpoint for the same instant).

A trajectory may start up to the start tolerance away from where the arm is: that offset is
faded out with a half-cosine over ``blend_time`` instead of being jumped (servoJ would try to
close it in one period).
"""
import numpy as np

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
        self.tracking_error = 0.0
        self.max_tracking_error = 0.0

    @property
    def time(self):
        """Time from start of the last setpoint handed out [s]."""
        return self.steps * self.period

    @property
    def duration(self):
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

    def next_setpoint(self):
        """Advance one period and return the setpoint positions [rad], shape (6,), for that time."""
        self.steps += 1
        return self.setpoint(self.time)

    def setpoint(self, time):
        """Commanded positions [rad], shape (6,), at ``time`` [s] from start (offset faded out)."""
        q, _ = self.interpolator(min(time, self.duration))
        if time < self.blend_time:
            q = q + self.offset * 0.5 * (1.0 + np.cos(np.pi * time / self.blend_time))
        return q
