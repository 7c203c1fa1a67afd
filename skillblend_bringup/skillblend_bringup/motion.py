"""Point-to-point joint moves for positioning the arm (home, a path's start). ROS-free.

A minimum-jerk (quintic) profile, rest to rest, timed so that no joint exceeds the given
fractions of the UR5e velocity and acceleration limits: for s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ the peak
of ṡ is 15/8 and of s̈ is 10/√3 (per unit distance and duration).
"""
import numpy as np

from skillblend_driver import ur5e

_PEAK_VELOCITY = 15.0 / 8.0
_PEAK_ACCELERATION = 10.0 / np.sqrt(3.0)


def minimum_jerk_duration(q0, q1, velocity_scale=0.3, acceleration_scale=0.3):
    """Shortest duration [s] of a quintic move q0 -> q1 within the scaled UR5e limits."""
    distance = np.abs(np.asarray(q1, float) - np.asarray(q0, float))
    v_max = velocity_scale * ur5e.VELOCITY_LIMITS
    a_max = acceleration_scale * ur5e.ACCELERATION_LIMITS
    return float(max(np.max(_PEAK_VELOCITY * distance / v_max), np.max(np.sqrt(_PEAK_ACCELERATION * distance / a_max)),
                     0.1))


def minimum_jerk_move(q0, q1, dt=0.002, duration=None, velocity_scale=0.3, acceleration_scale=0.3):
    """Sample a rest-to-rest quintic joint move.

    Parameters
    ----------
    q0, q1 : array_like, shape (6,)
        Start and goal [rad].
    dt : float
        Sample period [s].
    duration : float, optional
        [s]; default: :func:`minimum_jerk_duration`.

    Returns
    -------
    t : ndarray, shape (n,)
    q, qd, qdd : ndarray, shape (n, 6)
        [rad], [rad/s], [rad/s^2].
    """
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    if q0.shape != (ur5e.DOF,) or q1.shape != (ur5e.DOF,):
        raise ValueError(f'configurations must have {ur5e.DOF} joints')
    T = duration if duration is not None else minimum_jerk_duration(q0, q1, velocity_scale, acceleration_scale)
    n = max(int(np.ceil(T / dt)), 1) + 1
    t = np.linspace(0.0, T, n)
    tau = (t / T)[:, None]
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    sd = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / T
    sdd = (60 * tau - 180 * tau**2 + 120 * tau**3) / T**2
    d = q1 - q0
    return t, q0 + s * d, sd * d, sdd * d
