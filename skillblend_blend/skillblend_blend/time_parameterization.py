"""Time parameterisation under joint velocity/acceleration limits.

Skills keep their own timing; what is retimed here are the transfers and blends between them:

- :class:`Limits`: the UR5e limits times the user's scales (BlendOptions).
- :func:`min_time_1d` / :func:`min_transition_time`: time-optimal double-integrator bound
  from (q0, v0) to (q1, v1) per joint; the QP transition and LSPB gap segments start from it.
- :func:`shortest_fit`: grow-then-bisect search for the shortest duration a construction
  (LSPB gap segment, QP transition) fits in.
- :func:`trapezoid_move`: synchronised rest-to-rest straight-line move (trapezoidal path
  speed), the plain-concatenation baseline and the fallback transfer.
- :func:`topp_retime`: TOPP-style forward/backward pass over a geometric path (x = sdot^2
  on a grid in path length; the discretisation of Pham and Pham's TOPP-RA), time-optimal up
  to the grid, compared with the ``toppra`` package in bench/.
"""
import dataclasses

import numpy as np
from scipy.interpolate import CubicSpline

from skillblend_driver import ur5e

#: Default planning scales (BlendOptions 0 = these). Transfers are time-optimal, so a plan's peak
#: acceleration is the acceleration limit in use: 0.3 x 800 deg/s^2 = 4.2 rad/s^2 (three times
#: UR's own movej default of 1.4 rad/s^2; the bringup's moves use 0.3 too). At 0.5 the transfers
#: peaked at 7 rad/s^2, only 62 % below the 18 rad/s^2 step of plain DMP concatenation on the
#: reference sequence; bench/bench_blend.py prints that ratio and the durations per scale.
DEFAULT_VELOCITY_SCALE = 0.5
DEFAULT_ACCELERATION_SCALE = 0.3


@dataclasses.dataclass(frozen=True)
class Limits:
    """Joint limits in use for planning.

    Attributes
    ----------
    lower, upper : ndarray, shape (6,)
        Position bounds [rad].
    velocity : ndarray, shape (6,)
        [rad/s], already scaled.
    acceleration : ndarray, shape (6,)
        [rad/s^2], already scaled.
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray

    @classmethod
    def ur5e(cls, velocity_scale=0.0, acceleration_scale=0.0):
        """UR5e limits times the scales; 0 means the default (DEFAULT_*_SCALE). Scales must be in (0, 1].

        Raises
        ------
        ValueError
            For a scale that is negative, NaN, or above 1.
        """
        vs = _scale(velocity_scale, DEFAULT_VELOCITY_SCALE, 'velocity_scale')
        acs = _scale(acceleration_scale, DEFAULT_ACCELERATION_SCALE, 'acceleration_scale')
        return cls(ur5e.POSITION_LOWER.copy(), ur5e.POSITION_UPPER.copy(),
                   ur5e.VELOCITY_LIMITS * vs, ur5e.ACCELERATION_LIMITS * acs)


def _scale(value, default, name):
    value = float(value)
    if not np.isfinite(value) or value < 0.0 or value > 1.0:
        raise ValueError(f'{name} must be in (0, 1] (0 = default {default}); got {value}')
    return default if value == 0.0 else value


def min_time_1d(d, v0, v1, vmax, amax):
    """Minimum time of a double integrator from (0, v0) to (d, v1) with |v| <= vmax, |a| <= amax.

    Bang(-cruise)-bang; both signs of the first arc are tried and the shorter valid one kept.

    Parameters
    ----------
    d : float
        Displacement [rad].
    v0, v1 : float
        Boundary velocities [rad/s], inside [-vmax, vmax].
    vmax, amax : float
        Limits [rad/s], [rad/s^2], positive.

    Returns
    -------
    float
        Minimum duration [s].
    """
    best = np.inf
    for sign in (1.0, -1.0):
        dd, a0, a1 = sign * d, sign * v0, sign * v1
        peak2 = amax * dd + 0.5 * (a0 ** 2 + a1 ** 2)
        if peak2 < 0:
            continue
        vp = np.sqrt(peak2)
        if vp < max(a0, a1) - 1e-12:
            continue
        if vp <= vmax:
            T = (vp - a0) / amax + (vp - a1) / amax
        else:
            cruise = dd - ((vmax ** 2 - a0 ** 2) + (vmax ** 2 - a1 ** 2)) / (2 * amax)
            T = (vmax - a0) / amax + (vmax - a1) / amax + cruise / vmax
        best = min(best, T)
    return float(best)


def min_transition_time(q0, v0, q1, v1, limits):
    """Lower bound on a synchronised move's duration: the slowest joint's :func:`min_time_1d` [s]."""
    q0, v0, q1, v1 = (np.asarray(x, dtype=float) for x in (q0, v0, q1, v1))
    if np.any(np.abs(v0) > limits.velocity + 1e-9) or np.any(np.abs(v1) > limits.velocity + 1e-9):
        raise ValueError('a boundary velocity exceeds the velocity limit in use')
    return max(min_time_1d(q1[j] - q0[j], v0[j], v1[j], limits.velocity[j], limits.acceleration[j])
               for j in range(len(q0)))


def shortest_fit(attempt, first, growth, max_attempts, resolution=1):
    """Shortest duration that ``attempt`` accepts: grow from ``first``, then bisect back.

    The duration grows by ``growth`` (at least one sample) until ``attempt(n)`` returns a result;
    growth overshoots by up to that factor, so the span from the last failure is then bisected
    down to ``resolution`` samples.

    Parameters
    ----------
    attempt : callable
        n [samples] -> a result, or None when n does not fit.
    first : int
        First duration tried [samples].
    growth : float
        > 1.
    max_attempts : int
        Durations tried while growing (bisection comes on top).
    resolution : int
        Bisection stops when the failing and fitting durations are this close [samples].

    Returns
    -------
    result
        ``attempt``'s result for the shortest fitting duration found, or None if none fitted.
    """
    n, failed = int(first), None
    for _ in range(max_attempts):
        found = attempt(n)
        if found is not None:
            lo, hi = (failed, n) if failed is not None else (n, n)
            while hi - lo > resolution:
                mid = (lo + hi) // 2
                shorter = attempt(mid)
                lo, hi, found = (lo, mid, shorter) if shorter is not None else (mid, hi, found)
            return found
        failed, n = n, max(int(np.ceil(n * growth)), n + 1)
    return None


def trapezoid_move(q0, q1, limits, dt):
    """Synchronised rest-to-rest straight-line move, time-optimal along the line.

    Path speed has a trapezoidal profile; its duration is rounded up to whole ``dt`` by slowing
    the profile (which lowers velocity and acceleration, never raises them).

    Parameters
    ----------
    q0, q1 : array_like, shape (dof,)
        End configurations [rad].
    limits : Limits
    dt : float
        Sample period [s].

    Returns
    -------
    t : ndarray, shape (n,)
        From 0 [s], step ``dt``.
    q : ndarray, shape (n, dof)
        q[0] == q0 and q[-1] == q1 exactly.
    """
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float)
    d = q1 - q0
    moving = np.abs(d) > 1e-12
    if not moving.any():
        return np.array([0.0]), q0[None, :].copy()
    # s in [0, 1]; joint j moves d_j * s.
    sd_max = np.min(limits.velocity[moving] / np.abs(d[moving]))
    sdd_max = np.min(limits.acceleration[moving] / np.abs(d[moving]))
    T = min_time_1d(1.0, 0.0, 0.0, sd_max, sdd_max)
    n_steps = max(int(np.ceil(T / dt - 1e-9)), 1)
    t = np.arange(n_steps + 1) * dt
    s = _trapezoid_s(t * (T / (n_steps * dt)), T, sd_max, sdd_max)
    q = q0 + s[:, None] * d
    q[-1] = q1
    return t, q


def _trapezoid_s(tau, T, sd_max, sdd_max):
    """Rest-to-rest s(tau) from 0 to 1 in time T (bang-cruise-bang or bang-bang)."""
    ta = min(sd_max / sdd_max, T / 2.0)
    vp = sdd_max * ta
    s = np.where(tau < ta, 0.5 * sdd_max * tau ** 2,
                 np.where(tau <= T - ta, 0.5 * sdd_max * ta ** 2 + vp * (tau - ta),
                          1.0 - 0.5 * sdd_max * (T - tau) ** 2))
    return np.clip(s, 0.0, 1.0)


def topp_retime(path, limits, dt, start_velocity=None, end_velocity=None, margin=0.02):
    """Retime a geometric joint path as fast as ``limits`` allow (forward/backward TOPP pass).

    The path is parameterised by cumulative joint-space chord length s; with x = sdot^2 and
    u = sddot, each grid point constrains |q'(s) sdot| <= v and |q'(s) u + q''(s) x| <= a, and
    x[i+1] = x[i] + 2 ds u[i]. A backward pass computes the largest controllable x at each grid
    point, a forward pass the largest reachable; the result is resampled at ``dt`` on a cubic
    spline of the path. ``margin`` shrinks the limits slightly so the spline resampling stays
    inside the real limits.

    Parameters
    ----------
    path : array_like, shape (m, dof)
        Waypoints [rad], m >= 2, distinct consecutive points.
    limits : Limits
    dt : float
        Output sample period [s].
    start_velocity, end_velocity : array_like, shape (dof,), optional
        Joint velocity at the ends [rad/s]; only its magnitude along the path tangent is used
        (None = at rest).

    Returns
    -------
    t : ndarray, shape (n,)
    q : ndarray, shape (n, dof)
    """
    path = np.asarray(path, dtype=float)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-12])
    path = path[keep]
    if len(path) < 2:
        return np.array([0.0]), path[:1].copy()
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    spline = CubicSpline(s, path, bc_type='natural')
    dq = spline(s, 1)
    ddq = spline(s, 2)
    vlim = limits.velocity * (1.0 - margin)
    alim = limits.acceleration * (1.0 - margin)

    def u_range(i, x):
        lo, hi = -np.inf, np.inf
        for j in range(dq.shape[1]):
            c, b = dq[i, j], ddq[i, j] * x
            if abs(c) < 1e-9:
                if abs(b) > alim[j]:
                    return np.inf, -np.inf
                continue
            u1, u2 = (-alim[j] - b) / c, (alim[j] - b) / c
            lo, hi = max(lo, min(u1, u2)), min(hi, max(u1, u2))
        return lo, hi

    m = len(s)
    x_max = np.min((vlim / np.maximum(np.abs(dq), 1e-12)) ** 2, axis=1)
    for i in range(m):  # acceleration-limited maximum velocity curve, by bisection
        lo_x, hi_x = 0.0, x_max[i]
        if u_range(i, hi_x)[0] > u_range(i, hi_x)[1]:
            for _ in range(40):
                mid = 0.5 * (lo_x + hi_x)
                lo_u, hi_u = u_range(i, mid)
                lo_x, hi_x = (mid, hi_x) if lo_u <= hi_u else (lo_x, mid)
            x_max[i] = lo_x

    def path_speed2(v, i):
        # joint velocity v = q'(s) sdot  ->  sdot = v . q' / |q'|^2 (least squares)
        if v is None:
            return 0.0
        return float((np.dot(v, dq[i]) / np.dot(dq[i], dq[i])) ** 2)

    x_start = min(path_speed2(start_velocity, 0), x_max[0])
    x_end = min(path_speed2(end_velocity, -1), x_max[-1])
    ds = np.diff(s)
    # Backward pass: largest x[i] that can still decelerate into x[i+1].
    xb = x_max.copy()
    xb[-1] = x_end
    for i in range(m - 2, -1, -1):
        lo_x, hi_x = 0.0, xb[i]

        def ok(x, i=i):
            lo_u, hi_u = u_range(i, x)
            return lo_u <= hi_u and x + 2 * ds[i] * lo_u <= xb[i + 1] + 1e-12

        if not ok(hi_x):
            for _ in range(40):
                mid = 0.5 * (lo_x + hi_x)
                lo_x, hi_x = (mid, hi_x) if ok(mid) else (lo_x, mid)
            xb[i] = lo_x
    # Forward pass: accelerate as hard as allowed, never above the controllable set.
    x = np.zeros(m)
    x[0] = min(x_start, xb[0])
    for i in range(m - 1):
        hi_u = u_range(i, x[i])[1]
        x[i + 1] = max(min(xb[i + 1], x[i] + 2 * ds[i] * hi_u), 0.0)
    sd = np.sqrt(np.maximum(x, 0.0))
    dt_seg = 2 * ds / np.maximum(sd[:-1] + sd[1:], 1e-12)
    t_grid = np.concatenate([[0.0], np.cumsum(dt_seg)])
    # s(t) is piecewise quadratic (constant u per interval); sample it at dt.
    n_steps = max(int(np.ceil(t_grid[-1] / dt - 1e-9)), 1)
    t = np.arange(n_steps + 1) * dt
    tau = t * (t_grid[-1] / (n_steps * dt))  # stretch to whole samples (slower, still feasible)
    k = np.clip(np.searchsorted(t_grid, tau, side='right') - 1, 0, m - 2)
    u = (x[k + 1] - x[k]) / (2 * ds[k])
    h = tau - t_grid[k]
    s_t = np.clip(s[k] + sd[k] * h + 0.5 * u * h ** 2, 0.0, s[-1])
    q = spline(s_t)
    q[0], q[-1] = path[0], path[-1]
    return t, q
