"""Smoothness and timing metrics of a sampled joint trajectory: THE one metrics module.

Every figure in skillblend (blend service responses, the demo report, the driver's executed
runs) comes from :func:`compute_metrics`, so numbers are comparable.

Differentiation
---------------
Successive divided differences on the actual sample times (no uniform-dt assumption, no
smoothing)::

    qd[k]   = (q[k+1] - q[k]) / (t[k+1] - t[k])              k = 0..n-2   (interval velocities)
    qdd[k]  = (qd[k+1] - qd[k]) / ((t[k+2] - t[k]) / 2)       k = 0..n-3
    qddd[k] = (qdd[k+1] - qdd[k]) / ((t[k+3] - t[k]) / 3)     k = 0..n-4

On uniform samples these are the forward first, central second and third differences
(second-order accurate at the interval midpoints). A velocity discontinuity shows as one large
``||qd[k+1] - qd[k]||`` (``max_velocity_jump``) and a spike of height jump/dt in ``qdd``.
"""
import dataclasses

import numpy as np

#: Rate at which smoothness is measured [Hz]: positions taken every 20 ms (linear interpolation
#: between samples when the times do not fall on that grid), then differenced as above.
SMOOTHNESS_RATE = 50.0

#: Field names as in skillblend_msgs/msg/TrajectoryMetrics.
FIELDS = ('duration', 'peak_velocity', 'peak_acceleration', 'peak_jerk', 'rms_acceleration',
          'rms_jerk', 'max_velocity_jump', 'n_points')


@dataclasses.dataclass
class TrajectoryMetrics:
    """Metrics of one trajectory (names and units as skillblend_msgs/msg/TrajectoryMetrics).

    Attributes
    ----------
    duration : float
        t[-1] - t[0] [s].
    peak_velocity, peak_acceleration, peak_jerk : ndarray, shape (dof,)
        Per-joint max |qd| [rad/s], |qdd| [rad/s^2], |qddd| [rad/s^3].
    rms_acceleration : float
        RMS over samples of ||qdd|| [rad/s^2].
    rms_jerk : float
        RMS over samples of ||qddd|| [rad/s^3].
    max_velocity_jump : float
        Largest sample-to-sample ||qd[k+1] - qd[k]|| [rad/s].
    n_points : int
    """

    duration: float
    peak_velocity: np.ndarray
    peak_acceleration: np.ndarray
    peak_jerk: np.ndarray
    rms_acceleration: float
    rms_jerk: float
    max_velocity_jump: float
    n_points: int

    def to_dict(self):
        """Plain Python types (lists for arrays), keys = TrajectoryMetrics.msg fields."""
        out = {}
        for name in FIELDS:
            value = getattr(self, name)
            if isinstance(value, np.ndarray):
                out[name] = [float(v) for v in value]
            elif name == 'n_points':
                out[name] = int(value)
            else:
                out[name] = float(value)
        return out


def derivatives(t, q):
    """Divided-difference velocity, acceleration and jerk (see the module docstring).

    Parameters
    ----------
    t : array_like, shape (n,)
        Strictly increasing sample times [s].
    q : array_like, shape (n, dof)
        Joint positions [rad].

    Returns
    -------
    qd : ndarray, shape (n-1, dof)
    qdd : ndarray, shape (n-2, dof)
    qddd : ndarray, shape (n-3, dof)
        Empty (0 rows) when there are too few samples.
    """
    return _differences(*_validated(t, q))


def _differences(t, q):
    """:func:`derivatives` of already validated samples."""
    dof = q.shape[1]
    if len(t) < 2:
        empty = np.zeros((0, dof))
        return empty, empty, empty
    qd = np.diff(q, axis=0) / np.diff(t)[:, None]
    qdd = np.diff(qd, axis=0) / ((t[2:] - t[:-2]) / 2.0)[:, None] if len(t) >= 3 else np.zeros((0, dof))
    qddd = np.diff(qdd, axis=0) / ((t[3:] - t[:-3]) / 3.0)[:, None] if len(t) >= 4 else np.zeros((0, dof))
    return qd, qdd, qddd


def compute_metrics(t, q, rate=None):
    """Metrics of the trajectory ``q(t)``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Strictly increasing sample times [s].
    q : array_like, shape (n, dof)
        Joint positions [rad].
    rate : float, optional
        Measure on positions resampled at this rate [Hz] (e.g. SMOOTHNESS_RATE), the last
        sample kept; None = on the samples as given.

    Returns
    -------
    TrajectoryMetrics

    Raises
    ------
    ValueError
        On mismatched shapes, non-finite values or non-increasing times.
    """
    t, q = _validated(t, q)
    if rate is not None and len(t) > 1:
        t, q = resample(t, q, rate)
    dof = q.shape[1]
    qd, qdd, qddd = _differences(t, q)

    def peak(x):
        return np.abs(x).max(axis=0) if len(x) else np.zeros(dof)

    def rms_norm(x):
        return float(np.sqrt(np.mean(np.sum(x ** 2, axis=1)))) if len(x) else 0.0

    jumps = np.linalg.norm(np.diff(qd, axis=0), axis=1) if len(qd) >= 2 else np.zeros(0)
    return TrajectoryMetrics(
        duration=float(t[-1] - t[0]) if len(t) else 0.0,
        peak_velocity=peak(qd),
        peak_acceleration=peak(qdd),
        peak_jerk=peak(qddd),
        rms_acceleration=rms_norm(qdd),
        rms_jerk=rms_norm(qddd),
        max_velocity_jump=float(jumps.max()) if len(jumps) else 0.0,
        n_points=int(len(t)),
    )


def resample(t, q, rate):
    """Positions every 1 / ``rate`` [s] from t[0] (linear interpolation), plus the last sample.

    Returns
    -------
    t : ndarray, shape (m,)
    q : ndarray, shape (m, dof)
    """
    t, q = _validated(t, q)
    grid = t[0] + np.arange(int(np.floor((t[-1] - t[0]) * rate + 1e-9)) + 1) / rate
    if t[-1] - grid[-1] > 1e-9:
        grid = np.append(grid, t[-1])
    return grid, np.column_stack([np.interp(grid, t, q[:, j]) for j in range(q.shape[1])])


def _validated(t, q):
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    if t.ndim != 1 or q.ndim != 2 or q.shape[0] != t.shape[0]:
        raise ValueError(f'expected t (n,) and q (n, dof); got {t.shape} and {q.shape}')
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
        raise ValueError('trajectory contains NaN or inf')
    if len(t) > 1 and np.any(np.diff(t) <= 0):
        raise ValueError('sample times must be strictly increasing')
    return t, q
