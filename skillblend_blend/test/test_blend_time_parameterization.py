"""Time parameterisation never exceeds a limit; closed-form trapezoid times; TOPP near the bound."""
import numpy as np
import pytest

from skillblend_blend.metrics import derivatives
from skillblend_blend.time_parameterization import Limits, min_time_1d, topp_retime, trapezoid_move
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


def test_topp_on_a_curved_path_respects_limits_and_is_near_optimal():
    limits = Limits.ur5e()
    s = np.linspace(0, 1, 200)[:, None]
    path = ur5e.HOME + np.hstack([0.8 * s, 0.3 * np.sin(np.pi * s), -0.5 * s ** 2, 0.2 * s, 0 * s, 0.6 * s])
    t, q = topp_retime(path, limits, DT)
    assert np.allclose(q[0], path[0]) and np.allclose(q[-1], path[-1])
    assert within(t, q, limits, rel=1e-2)
    # no faster than the straight-line time-optimal bound over the same end points
    lower = max(min_time_1d(path[-1, j] - path[0, j], 0, 0, limits.velocity[j], limits.acceleration[j])
                for j in range(6))
    assert lower <= t[-1] <= 1.5 * lower


@pytest.mark.parametrize('value', [-0.1, 1.5, float('nan')])
def test_impossible_scales_rejected(value):
    with pytest.raises(ValueError, match='scale'):
        Limits.ur5e(value, 0.5)
