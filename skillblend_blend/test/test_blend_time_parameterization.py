"""Time parameterisation never exceeds a limit: closed-form trapezoid times, UR defaults, retiming on the path."""
import numpy as np
import pytest

from skillblend_blend.metrics import derivatives
from skillblend_blend.retime import retime
from skillblend_blend.time_parameterization import Limits, min_time_1d, trapezoid_move
from skillblend_driver import ur5e

DT = 0.002


def within(t, q, limits, rel=1e-6):
    qd, qdd, _ = derivatives(t, q)
    return (np.all(np.abs(qd) <= limits.velocity * (1 + rel))
            and np.all(np.abs(qdd) <= limits.acceleration * (1 + rel)))


def test_min_time_closed_forms():
    # rest to rest, triangular: T = 2 sqrt(d / a); trapezoidal: d / v + v / a
    assert min_time_1d(0.5, 0, 0, 10.0, 2.0) == pytest.approx(2 * np.sqrt(0.25))
    assert min_time_1d(3.0, 0, 0, 1.0, 2.0) == pytest.approx(3.0 + 0.5)
    # already at cruise speed both ends: d / v
    assert min_time_1d(2.0, 1.0, 1.0, 1.0, 5.0) == pytest.approx(2.0)
    # moving away from the target first needs to turn around
    assert min_time_1d(0.1, -1.0, 0.0, 2.0, 1.0) > 1.0


@pytest.mark.parametrize('scale', [0.1, 0.5, 1.0])
def test_trapezoid_never_exceeds_and_is_time_optimal(scale):
    limits = Limits.ur5e(scale, scale)
    q1 = np.array([0.30, -1.67, 1.56, -1.43, -1.60, -2.83])
    t, q = trapezoid_move(ur5e.HOME, q1, limits, DT)
    assert np.array_equal(q[0], ur5e.HOME) and np.array_equal(q[-1], q1)
    assert within(t, q, limits, rel=1e-6)
    # the slowest joint (wrist 3, 1.26 rad) decides: its closed-form time, rounded up to dt
    d = np.abs(q1 - ur5e.HOME).max()
    T = min_time_1d(d, 0, 0, limits.velocity[5], limits.acceleration[5])
    assert T <= t[-1] <= T + DT + 1e-12


def curved_path(n=4001):
    s = np.linspace(0, 1, n)[:, None]
    x = s - np.sin(2 * np.pi * s) / (2 * np.pi)  # taught: rest to rest
    return ur5e.HOME + np.hstack([0.8 * x, 0.3 * np.sin(np.pi * x), -0.5 * x ** 2, 0.2 * x, 0 * x, 0.6 * x])


def test_retimed_path_is_the_same_path_inside_every_limit():
    # Before the fix, topp_retime exceeded its acceleration limit by 3-13 % (checked only at grid
    # points); the retiming is now checked on its samples (v, a and j, finite differences).
    limits = Limits.ur5e(0, 0, 0.06)
    taught = curved_path()
    q, _ = retime(taught, DT, limits)
    assert np.array_equal(q[0], taught[0]) and np.array_equal(q[-1], taught[-1])
    qd, qdd, qddd = derivatives(np.arange(len(q)) * DT, q)
    assert np.all(np.abs(qd) <= limits.velocity * (1 + 1e-6))
    assert np.all(np.abs(qdd) <= limits.acceleration * (1 + 1e-6))
    # jerk: the limit, or the path's own at taught timing where that is higher (documented)
    own = np.abs(np.diff(taught, n=3, axis=0)).max(axis=0) / DT ** 3
    assert np.all(np.abs(qddd) <= np.maximum(limits.jerk, own) * (1 + 1e-6))
    # the same path: every retimed sample within 1e-3 rad of the taught polyline
    dist = np.array([np.min(np.abs(taught - x).max(axis=1)) for x in q[::5]])
    assert dist.max() <= 1e-3
    # faster than taught (8 s), never faster than the straight line's time-optimal bound
    lower = max(min_time_1d(taught[-1, j] - taught[0, j], 0, 0, limits.velocity[j], limits.acceleration[j])
                for j in range(6))
    assert lower <= (len(q) - 1) * DT < 8.0
    # taught rest to rest, retimed rest to rest: q' = 0 at both ends, so q' sqrt(b) is too
    assert np.abs(np.diff(q[:2], axis=0)).max() / DT < 1e-4 and np.abs(np.diff(q[-2:], axis=0)).max() / DT < 1e-4


def test_defaults_are_ur_movej_and_one_source():
    from skillblend_blend import time_parameterization as tp
    limits = Limits.ur5e()
    assert np.allclose(limits.velocity, 1.05) and np.allclose(limits.acceleration, 1.4)
    assert np.allclose(limits.jerk, tp.DEFAULT_JERK)
    assert np.all(limits.jerk <= ur5e.JERK_LIMITS)
    assert np.allclose(Limits.ur5e(0, 0, 0.5).jerk, 0.5 * ur5e.JERK_LIMITS)


def test_jerk_limited_move_between_moving_states_meets_both_states_exactly():
    from skillblend_blend.jerk_limited import boundary_state, move
    limits = Limits.ur5e()
    q0, q1 = ur5e.HOME, ur5e.HOME + np.array([0.5, -0.3, 0.2, 0.0, 0.1, -0.8])
    v0, a0 = np.full(6, 0.2), np.full(6, -0.5)
    v1, a1 = np.full(6, -0.1), np.full(6, 0.3)
    mv = move(q0, v0, a0, q1, v1, a1, limits, DT)
    assert np.array_equal(mv.q[0], q0) and np.array_equal(mv.q[-1], q1)
    # the samples' own end states are the requested ones, to O(j dt)
    for at, (v, a) in (('start', (v0, a0)), ('end', (v1, a1))):
        _, vs, acs = boundary_state(mv.q, DT, at)
        assert np.allclose(vs, v, atol=limits.jerk.max() * DT ** 2) and np.allclose(acs, a, atol=limits.jerk.max() * DT)
    qd, qdd, qddd = derivatives(mv.t, mv.q)
    assert np.all(np.abs(qd) <= limits.velocity * (1 + 1e-6))
    assert np.all(np.abs(qdd) <= limits.acceleration * (1 + 1e-3))
    assert np.all(np.abs(qddd) <= limits.jerk * (1 + 1e-3))


@pytest.mark.parametrize('value', [-0.1, 1.5, float('nan')])
def test_impossible_scales_rejected(value):
    with pytest.raises(ValueError, match='scale'):
        Limits.ur5e(value, 0.5)


def test_retiming_a_straight_line_is_near_the_jerk_limited_time_optimum():
    # Along a straight line the fastest replay under (v, a, j) is the time-optimal rest-to-rest
    # jerk-limited move, Ruckig's answer. TOPP-RA plus a moving average of the path speed (the
    # retiming before) took 1.61 x that; the jerk-constrained path speed takes 1.05 x.
    from skillblend_blend import jerk_limited

    limits = Limits.ur5e(0, 0, 0.06)
    x = np.linspace(0, 1, int(8.0 / DT) + 1)[:, None]
    goal = ur5e.HOME + np.array([1.0, -0.5, 0.8, 0.0, 0.0, 0.3])
    taught = ur5e.HOME + x ** 3 * (10 - 15 * x + 6 * x ** 2) * (goal - ur5e.HOME)  # 8 s, minimum jerk
    q, _ = retime(taught, DT, limits)
    zero = np.zeros(6)
    optimum = jerk_limited.move(ur5e.HOME, zero, zero, goal, zero, zero, limits, DT).duration
    assert optimum - DT <= (len(q) - 1) * DT <= 1.07 * optimum
    _, qdd, qddd = derivatives(np.arange(len(q)) * DT, q)
    assert np.all(np.abs(qdd) <= limits.acceleration * (1 + 1e-6))
    assert np.all(np.abs(qddd) <= limits.jerk * (1 + 1e-6))
