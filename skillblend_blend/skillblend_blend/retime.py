"""Replay a sampled skill along its own path as fast as (v, a, j) allow (toppra, then jerk smoothing).

1. The path is the skill's samples as a cubic spline in their taught time s (so ``q(s)`` is the
   skill itself and every retimed sample lies on it).
2. TOPP-RA (``toppra``, Pham and Pham 2018) finds the fastest path speed ṡ(s) from rest to rest
   under the joint velocity and acceleration limits (times a margin), on a grid of knots, with
   the speed also capped where the path's own third derivative would exceed the jerk limit.
3. That speed profile, piecewise constant in s̈ (jerk unbounded), is sampled in time and
   smoothed with a moving average ``2 a / j`` long: s̈ becomes continuous with a bounded rate
   of change, the area under ṡ (the path length) is kept exactly, and the move takes one
   averaging window longer (2 s at the default 1.4 rad/s^2 and 1.4 rad/s^3). Averaging can
   lift the speed above TOPP-RA's where that hugs its limit curve (a curved stretch of the
   path): the check below catches it.
4. The retimed samples are checked against the limits (finite differences, as everywhere); if
   they exceed one, the margin of step 2 is lowered and the whole is repeated. The jerk bound
   of that check is the limit or the skill's own peak jerk at taught timing, whichever is
   higher: a path's own roughness is the learning's to remove, retiming only must not add to it.

The retimed skill starts and ends at rest at the skill's own end points. Where that is no
shorter than the taught timing and the taught timing is inside the same limits, the taught
timing is returned (it is then the faster of the two).

The limits a skill is retimed under are its own smoothness (:func:`skill_limits`, applied by
the sequencer): its taught peak |q̈| and peak jerk, capped by the scales a user set.
"""
import dataclasses

import numpy as np
from scipy.interpolate import CubicSpline

#: Spacing of the TOPP-RA grid [s of taught time]: 50 knots per taught second.
GRID_DT = 0.02
#: First margin on (v, a) handed to TOPP-RA, lowered by MARGIN_STEP until the check passes.
FIRST_MARGIN = 0.95
MARGIN_STEP = 0.9
MAX_TRIES = 12
#: Largest speed-up over the taught timing [1].
MAX_SPEEDUP = 4.0


class RetimeError(ValueError):
    """No retiming inside the limits was found."""


def skill_limits(q, dt, limits, acceleration_cap=None, jerk_cap=None):
    """The limits a skill is retimed under: its own smoothness, not the planning limits.

    Retiming under the planning limits (UR movej 1.4 rad/s^2 and DEFAULT_JERK 1.4 rad/s^3)
    made the learned skills slower than taught (1.2-1.4 x: their own 50 Hz peaks are 0.8-0.9
    rad/s^2 and 4-6 rad/s^3, the jerk limit bound). A skill is instead replayed as fast as
    its own peak |q̈| and peak jerk at taught timing allow (the largest over the joints, by
    finite differences at ``dt`` as the retimed samples are checked; at 50 Hz they read no
    higher), each capped where the user set a scale, and the planning velocity limit.

    Parameters
    ----------
    q : ndarray, shape (n, dof)
        Skill samples at taught timing [rad], period ``dt`` [s].
    limits : time_parameterization.Limits
        The planning limits (their velocity and position bounds are kept).
    acceleration_cap, jerk_cap : ndarray, shape (dof,), optional
        Upper bounds [rad/s^2], [rad/s^3] (the UR5e limits x the user's scales), None = none.

    Returns
    -------
    time_parameterization.Limits
    """
    x, h = np.asarray(q, dtype=float), dt
    dof = x.shape[1]
    acc = np.full(dof, np.abs(np.diff(x, n=2, axis=0)).max() / h ** 2 if len(x) > 2 else 0.0)
    jerk = np.full(dof, np.abs(np.diff(x, n=3, axis=0)).max() / h ** 3 if len(x) > 3 else 0.0)
    # a skill that barely moves keeps at least the planning limits
    acc, jerk = np.maximum(acc, 1e-3 * limits.acceleration), np.maximum(jerk, 1e-3 * limits.jerk)
    if acceleration_cap is not None:
        acc = np.minimum(acc, acceleration_cap)
    if jerk_cap is not None:
        jerk = np.minimum(jerk, jerk_cap)
    return dataclasses.replace(limits, acceleration=acc, jerk=jerk)


def retime(q, dt, limits, covariance=None):
    """Fastest replay of the sampled path ``q`` (period ``dt``) inside ``limits``.

    Parameters
    ----------
    q : ndarray, shape (n, dof)
        Skill samples [rad] at taught timing, n >= 4.
    dt : float
        Sample period [s] (taught and output).
    limits : time_parameterization.Limits
        Velocity, acceleration and jerk limits in use.
    covariance : ndarray, shape (n, dof, dof), optional
        GMR Σ(τ) [rad^2]; carried along (the sample nearest in taught time).

    Returns
    -------
    q : ndarray, shape (m, dof)
        Retimed samples [rad], same ends, at rest at both ends.
    covariance : ndarray, shape (m, dof, dof) or None

    Raises
    ------
    RetimeError
    """
    q = np.asarray(q, dtype=float)
    n = len(q)
    if n < 4:
        raise RetimeError('a skill needs at least 4 samples to be retimed')
    tau = np.arange(n) * dt
    path = CubicSpline(tau, q, bc_type='natural')
    grid = np.linspace(0.0, tau[-1], max(int(np.ceil(tau[-1] / GRID_DT)), 3) + 1)
    taught = np.abs(np.diff(q, n=3, axis=0)).max(axis=0) / dt ** 3
    check = dataclasses.replace(limits, jerk=np.maximum(limits.jerk, taught))
    margin = FIRST_MARGIN
    problem = 'not attempted'
    for _ in range(MAX_TRIES):
        s = _speed_profile(path, grid, limits, margin, dt)
        if s is None:
            problem = 'toppra found no parameterisation'
        else:
            out = path(s)
            out[0], out[-1] = q[0], q[-1]
            problem = limit_problem(out, dt, check)
            if problem is None and len(out) >= n and limit_problem(q, dt, check) is None:
                # the taught timing is inside the same limits and no slower: it is the fastest
                return q.copy(), None if covariance is None else np.asarray(covariance).copy()
            if problem is None:
                cov = None
                if covariance is not None:
                    cov = np.asarray(covariance)[np.clip(np.round(s / dt).astype(int), 0, n - 1)]
                return out, cov
        margin *= MARGIN_STEP
    if limit_problem(q, dt, check) is None:
        # no faster replay found, and the taught timing is inside the same limits
        return q.copy(), None if covariance is None else np.asarray(covariance).copy()
    raise RetimeError(f'no retiming inside the limits ({problem})')


def _speed_profile(path, grid, limits, margin, dt):
    """Path positions s(t_k) [s of taught time] at t_k = k dt, or None if TOPP-RA fails."""
    # imported when retiming is asked for: toppra costs 1.4 s of CPU to import (the node starts
    # without it)
    import toppra
    import toppra.algorithm
    import toppra.constraint

    toppra.setup_logging('WARNING')
    # A seventh, virtual coordinate equal to the taught time bounds the speed-up where the skill
    # rests (there the joints alone do not bound the path speed and acceleration): at most
    # MAX_SPEEDUP x the taught speed, reached in no less than a / j.
    rise = float(np.min(limits.acceleration / limits.jerk))
    alim = np.vstack([np.stack([-limits.acceleration, limits.acceleration], axis=1) * margin,
                      [[-MAX_SPEEDUP / rise, MAX_SPEEDUP / rise]]])
    spline = toppra.SplineInterpolator(path.x, np.column_stack([path(path.x), path.x]))

    def vlim(s):
        # The joint velocity limits, and the path speed at which the path's own third derivative
        # alone reaches the jerk limit (|dq3/ds3| sdot^3 <= j), as joint velocities |dq/ds| sdot.
        d1, d3 = np.abs(path(s, 1)), np.abs(path(s, 3))
        sd = np.min(np.cbrt(limits.jerk * margin / np.maximum(d3, 1e-12)))
        v = np.minimum(limits.velocity * margin, np.maximum(d1 * sd, 1e-9))
        return np.vstack([np.stack([-v, v], axis=1), [[-MAX_SPEEDUP, MAX_SPEEDUP]]])

    instance = toppra.algorithm.TOPPRA([toppra.constraint.JointVelocityConstraintVarying(vlim),
                                        toppra.constraint.JointAccelerationConstraint(alim)],
                                       spline, gridpoints=grid)
    sd = instance.compute_parameterization(0.0, 0.0)[1]
    if sd is None or not np.all(np.isfinite(sd)):
        return None
    sd = np.maximum(sd, 0.0)
    ds = np.diff(grid)
    # constant s̈ per grid interval: its duration and s(t) inside it
    seg_t = 2.0 * ds / np.maximum(sd[:-1] + sd[1:], 1e-12)
    t_grid = np.concatenate([[0.0], np.cumsum(seg_t)])
    t = np.arange(int(np.ceil(t_grid[-1] / dt)) + 1) * dt
    k = np.clip(np.searchsorted(t_grid, t, side='right') - 1, 0, len(ds) - 1)
    u = (sd[k + 1] ** 2 - sd[k] ** 2) / (2.0 * ds[k])
    h = np.minimum(t - t_grid[k], seg_t[k])
    s = np.clip(grid[k] + sd[k] * h + 0.5 * u * h ** 2, 0.0, grid[-1])
    s[-1] = grid[-1]
    # Jerk-limited smoothing of the path speed: a moving average 2 a / j long (a step of s̈ from
    # +a to -a becomes a ramp at the jerk limit, so s̈ is continuous). It keeps the sum of the
    # speed samples, i.e. the path length, and the bounds of s̈; it pads the rests at both ends.
    width = max(int(round(2.0 * float(np.min(limits.acceleration / limits.jerk)) / dt)), 1)
    speed = np.convolve(np.diff(s), np.ones(width) / width)
    s = np.concatenate([[0.0], np.cumsum(speed)])
    if not s[-1] > 0:
        return None
    return np.clip(s * (grid[-1] / s[-1]), 0.0, grid[-1])  # rounding of the sum only


def limit_problem(q, dt, limits, tolerance=1e-6):
    """Describe the first limit the samples exceed (finite differences at ``dt``), or None."""
    v = np.diff(q, axis=0) / dt
    a = np.diff(v, axis=0) / dt
    j = np.diff(a, axis=0) / dt
    for name, x, lim in (('velocity', v, limits.velocity), ('acceleration', a, limits.acceleration),
                         ('jerk', j, limits.jerk)):
        ratio = float((np.abs(x) / lim).max()) if len(x) else 0.0
        if ratio > 1.0 + tolerance:
            return f'{name} {ratio:.3f} x its limit'
    if np.any(q < limits.lower) or np.any(q > limits.upper):
        return 'position limit'
    return None
