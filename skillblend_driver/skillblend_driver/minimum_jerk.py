"""The minimum-jerk (quintic) profile and the rest-to-rest joint move built on it. ROS-free.

s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ on τ ∈ [0, 1] goes from 0 to 1 with zero velocity and acceleration at
both ends (Flash and Hogan, 1985). Per unit distance and duration the peak of ṡ is 15/8, of s̈
10/√3 and of the jerk 60 (at both ends), which times a move so that no joint exceeds the given
fractions of the UR5e velocity, acceleration and jerk limits. (Without the jerk bound a short
move timed by acceleration alone has a jerk growing as 1/√distance: 375 rad/s^3 for 10 mrad.)
This is the one quintic of the code base: positioning moves (home, a path's start), the GMR
skills' start/goal bending and the scripted test task use it.
"""
import numpy as np

from skillblend_driver import ur5e

_PEAK_VELOCITY = 15.0 / 8.0
_PEAK_ACCELERATION = 10.0 / np.sqrt(3.0)
_PEAK_JERK = 60.0


def profile(tau):
    """The quintic and its first two derivatives with respect to τ.

    Parameters
    ----------
    tau : array_like
        Phase, clipped to [0, 1].

    Returns
    -------
    s, ds, dds : ndarray, shape of ``tau``
        s(τ), ds/dτ, d²s/dτ² [1].
    """
    tau = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    s = tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)
    ds = 30.0 * tau ** 2 * (1.0 - tau) ** 2
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
    return s, ds, dds


def minimum_jerk_duration(q0, q1, velocity_scale=0.3, acceleration_scale=0.3, jerk_scale=0.3):
    """Shortest duration [s] (at least 0.1 s) of a quintic move q0 -> q1 within the scaled UR5e limits.

    The scales are fractions of ``ur5e.VELOCITY_LIMITS``, ``ACCELERATION_LIMITS`` and ``JERK_LIMITS``.
    """
    distance = np.abs(np.asarray(q1, float) - np.asarray(q0, float))
    v_max = velocity_scale * ur5e.VELOCITY_LIMITS
    a_max = acceleration_scale * ur5e.ACCELERATION_LIMITS
    j_max = jerk_scale * ur5e.JERK_LIMITS
    return float(max(np.max(_PEAK_VELOCITY * distance / v_max), np.max(np.sqrt(_PEAK_ACCELERATION * distance / a_max)),
                     np.max(np.cbrt(_PEAK_JERK * distance / j_max)), 0.1))


def minimum_jerk_move(q0, q1, dt=ur5e.CONTROL_PERIOD, duration=None, velocity_scale=0.3, acceleration_scale=0.3,
                      jerk_scale=0.3):
    """Sample a rest-to-rest quintic joint move.

    Parameters
    ----------
    q0, q1 : array_like, shape (6,)
        Start and goal [rad].
    dt : float
        Sample period [s].
    duration : float, optional
        [s]; default: :func:`minimum_jerk_duration`.
    velocity_scale, acceleration_scale, jerk_scale : float
        Fractions of the UR5e limits the default duration respects.

    Returns
    -------
    t : ndarray, shape (n,)
        [s], from 0 to the duration.
    q, qd, qdd : ndarray, shape (n, 6)
        [rad], [rad/s], [rad/s^2].
    """
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    if q0.shape != (ur5e.DOF,) or q1.shape != (ur5e.DOF,):
        raise ValueError(f'configurations must have {ur5e.DOF} joints')
    T = duration if duration is not None else minimum_jerk_duration(q0, q1, velocity_scale, acceleration_scale,
                                                                    jerk_scale)
    n = max(int(np.ceil(T / dt)), 1) + 1
    t = np.linspace(0.0, T, n)
    s, ds, dds = profile(t / T)
    d = q1 - q0
    return t, q0 + s[:, None] * d, (ds / T)[:, None] * d, (dds / T ** 2)[:, None] * d
