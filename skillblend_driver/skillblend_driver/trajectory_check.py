"""Validation of a joint trajectory's arrays before the driver executes it.

Everything is checked before the arm moves: finite numbers, the UR joint names (a permuted
order is reordered, unknown or missing names are rejected), strictly increasing time, the
UR5e position, velocity and acceleration limits (from the given fields, or from finite
differences of the positions when absent) and a start within tolerance of the current state.
"""
import dataclasses

import numpy as np

from skillblend_driver import ur5e


class TrajectoryError(ValueError):
    """The trajectory must not be executed; the message says what and why."""


@dataclasses.dataclass
class CheckedTrajectory:
    """A validated trajectory in UR joint order.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Time from start [s], strictly increasing, ``t[0] >= 0``.
    q : ndarray, shape (n, 6)
        Positions [rad].
    qd, qdd : ndarray, shape (n, 6), or None
        Velocities [rad/s] and accelerations [rad/s^2] when the message gave them.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray | None = None
    qdd: np.ndarray | None = None

    @property
    def duration(self):
        """Time of the last point [s]."""
        return float(self.t[-1])


def _reorder(names, arrays):
    names = list(names)
    unknown = [n for n in names if n not in ur5e.JOINT_NAMES]
    if unknown:
        raise TrajectoryError(f'unknown joint names {unknown}; expected the UR names {list(ur5e.JOINT_NAMES)}')
    if len(set(names)) != len(names):
        raise TrajectoryError(f'duplicate joint names in {names}')
    missing = [n for n in ur5e.JOINT_NAMES if n not in names]
    if missing:
        raise TrajectoryError(f'missing joints {missing}; all six UR joints are required')
    order = [names.index(n) for n in ur5e.JOINT_NAMES]
    return [None if a is None else a[:, order] for a in arrays]


def _check_limit(name, values, limits, unit, t, source):
    over = np.abs(values) - limits
    if np.any(over > 1e-9):
        i, j = np.unravel_index(np.argmax(over), over.shape)
        raise TrajectoryError(
            f'{name} limit exceeded{source}: {ur5e.JOINT_NAMES[j]} reaches {values[i, j]:.4g} {unit} '
            f'at t = {t[i]:.3f} s (limit +-{limits[j]:.4g} {unit})')


def check_trajectory(joint_names, t, q, qd=None, qdd=None, current_q=None, start_tolerance=0.05,
                     velocity_limits=ur5e.VELOCITY_LIMITS, acceleration_limits=ur5e.ACCELERATION_LIMITS):
    """Validate a trajectory; return it in UR joint order or raise :class:`TrajectoryError`.

    Parameters
    ----------
    joint_names : sequence of str, length 6
        The message's joint names, any order.
    t : array_like, shape (n,)
        Time from start [s].
    q : array_like, shape (n, 6)
        Positions [rad], columns in ``joint_names`` order.
    qd, qdd : array_like, shape (n, 6), optional
        Velocities [rad/s] and accelerations [rad/s^2]; finite differences of ``q`` are
        checked against the limits when absent.
    current_q : array_like, shape (6,), optional
        The current joint state [rad], UR order; the first point must be within
        ``start_tolerance`` [rad] of it on every joint.
    velocity_limits, acceleration_limits : ndarray, shape (6,)
        [rad/s], [rad/s^2].

    Returns
    -------
    CheckedTrajectory
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    q = np.asarray(q, dtype=float)
    n = len(t)
    if n == 0:
        raise TrajectoryError('the trajectory has no points')
    if q.ndim != 2 or q.shape != (n, len(joint_names)):
        raise TrajectoryError(f'positions have shape {q.shape}, expected ({n}, {len(joint_names)}): '
                              'every point needs one position per joint')
    arrays = [q]
    for label, a in (('velocities', qd), ('accelerations', qdd)):
        if a is not None:
            a = np.asarray(a, dtype=float)
            if a.shape != q.shape:
                raise TrajectoryError(f'{label} have shape {a.shape}, expected {q.shape}')
        arrays.append(a)
    for label, a in zip(('time_from_start', 'positions', 'velocities', 'accelerations'), [t] + arrays):
        if a is not None and not np.all(np.isfinite(a)):
            raise TrajectoryError(f'{label} contain non-finite values (NaN or inf)')
    q, qd, qdd = _reorder(joint_names, arrays)
    if t[0] < 0:
        raise TrajectoryError(f'time_from_start of the first point is negative ({t[0]:.3f} s)')
    if n > 1 and np.any(np.diff(t) <= 0):
        i = int(np.argmax(np.diff(t) <= 0))
        raise TrajectoryError(f'time_from_start is not strictly increasing: point {i + 1} at {t[i + 1]:.4f} s '
                              f'follows {t[i]:.4f} s')
    if n == 1 and t[0] <= 0:
        raise TrajectoryError('a single-point trajectory needs time_from_start > 0')

    low = ~(q >= ur5e.POSITION_LOWER)
    high = ~(q <= ur5e.POSITION_UPPER)
    if np.any(low | high):
        i, j = np.argwhere(low | high)[0]
        bound = ur5e.POSITION_LOWER[j] if low[i, j] else ur5e.POSITION_UPPER[j]
        raise TrajectoryError(f'position limit exceeded: {ur5e.JOINT_NAMES[j]} = {q[i, j]:.4f} rad at '
                              f't = {t[i]:.3f} s (limit {bound:.4f} rad)')

    if qd is not None:
        _check_limit('velocity', qd, velocity_limits, 'rad/s', t, '')
    if qdd is not None:
        _check_limit('acceleration', qdd, acceleration_limits, 'rad/s^2', t, '')
    if n > 1 and (qd is None or qdd is None):
        # Mean velocity of each segment, and the change between segments: lower bounds of what
        # any interpolation through these samples needs.
        dt = np.diff(t)
        v = np.diff(q, axis=0) / dt[:, None]
        if qd is None:
            _check_limit('velocity', v, velocity_limits, 'rad/s', t[1:], ' (finite differences of the positions)')
        if qdd is None and n > 2:
            a = np.diff(v, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None]
            _check_limit('acceleration', a, acceleration_limits, 'rad/s^2', t[1:-1],
                         ' (finite differences of the positions)')

    if current_q is not None:
        current_q = np.asarray(current_q, dtype=float).reshape(-1)
        gap = np.abs(q[0] - current_q)
        if np.any(gap > start_tolerance):
            j = int(np.argmax(gap))
            raise TrajectoryError(
                f'start too far from the current joint state: {ur5e.JOINT_NAMES[j]} starts at {q[0, j]:.4f} rad, '
                f'the arm is at {current_q[j]:.4f} rad (difference {gap[j]:.4f} rad > start_tolerance '
                f'{start_tolerance:.4f} rad)')
    return CheckedTrajectory(t=t, q=q, qd=qd, qdd=qdd)
