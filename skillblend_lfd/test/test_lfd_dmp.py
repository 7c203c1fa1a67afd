"""Joint DMP: reproduction, moved goals, exact integration, temporal scaling, the g ~ y0 case,
rest at both ends (no start transient, converged at the goal), samples exactly dt apart."""
import numpy as np
import pytest

from skillblend_lfd.dmp import (
    DMP,
    SETTLE_POSITION,
    SETTLE_VELOCITY,
    basis_centers_widths,
    fit_dmp,
    forcing_features,
)


def min_jerk(s):
    return s ** 3 * (10 - 15 * s + 6 * s * s)


def demo(n=1501, duration=3.0):
    """Three joints: a min-jerk move, a move with a bump, and one that goes out and back (g == y0)."""
    t = np.linspace(0.0, duration, n)
    s = t / duration
    y = np.column_stack([
        0.2 + 0.6 * min_jerk(s),
        -1.0 - 0.4 * min_jerk(s) + 0.1 * np.sin(np.pi * s) ** 2,
        0.5 + 0.3 * np.sin(np.pi * s) ** 2,
    ])
    return t, y


def euler_rollout(d, y0, g, tau, h=1e-4):
    """Independent integration of the ODE as written in the module docstring, by explicit Euler
    at a small step: canonical x' = -alpha_x x / tau, minimum-jerk reference r, gate 4 s (1 - s)."""
    c, w = basis_centers_widths(d.n_basis, d.alpha_x)
    scale = np.where(d.scale_mode, g - y0, d.scale)
    y, v, x = y0.copy(), np.zeros_like(y0), 1.0
    out = []
    for k in range(int(round(tau / h)) + 1):
        out.append(y.copy())
        s = min(k * h / tau, 1.0)
        r = y0 + (g - y0) * min_jerk(s)
        rd = (g - y0) * 30 * s ** 2 * (1 - s) ** 2 / tau
        rdd = (g - y0) * 60 * s * (1 - s) * (1 - 2 * s) / tau ** 2
        f = (forcing_features(np.array([x]), c, w) @ d.weights)[0] / x * 4 * s * (1 - s) * scale
        a = (d.alpha_y * (d.beta_y * (r - y) + tau * (rd - v)) + f) / tau ** 2 + rdd
        y, v, x = y + v * h, v + a * h, x - d.alpha_x * x / tau * h
    return np.linspace(0, tau, len(out)), np.array(out)


def test_reproduces_its_demo_with_small_rmse_against_range():
    t, y = demo()
    d = fit_dmp(t, y, n_basis=20)
    tt, yy, _, _ = d.rollout()
    assert np.allclose(tt, t)
    rmse = np.sqrt(np.mean((yy - y) ** 2, axis=0))
    assert np.all(rmse < 0.02 * np.ptp(y, axis=0)), rmse
    assert np.allclose(yy[-1], y[-1], atol=0.01 * np.ptp(y, axis=0).max())


def test_default_basis_functions_still_follow_the_demo():
    t, y = demo()
    d = fit_dmp(t, y)
    assert d.n_basis == 20 and d.alpha_y == 48 and d.beta_y == 12 and np.isclose(d.alpha_x, -np.log(0.01))
    _, yy, _, _ = d.rollout()
    assert np.all(np.sqrt(np.mean((yy - y) ** 2, axis=0)) < 0.05 * np.ptp(y, axis=0))


def test_rollout_matches_fine_euler_integration_of_the_ode():
    t, y = demo()
    d = fit_dmp(t, y)
    g = y[-1] + np.array([0.1, -0.05, 0.1])
    te, ye = euler_rollout(d, y[0], g, d.tau)
    tt, yy, _, _ = d.rollout(goal=g, dt=0.01, settle=False)
    ye_at = np.column_stack([np.interp(tt, te, ye[:, i]) for i in range(3)])
    assert np.abs(yy - ye_at).max() < 2e-3   # Euler's own error at h = 1e-4 dominates


def test_velocity_and_acceleration_are_the_derivatives_of_position():
    t, y = demo()
    _, yy, yd, ydd = fit_dmp(t, y).rollout()
    assert np.allclose(np.gradient(yy, t, axis=0)[5:-5], yd[5:-5], atol=1e-3)
    assert np.allclose(np.gradient(yd, t, axis=0)[5:-5], ydd[5:-5], atol=2e-2 * np.abs(ydd).max())


@pytest.mark.parametrize('shift', [0.05, -0.2, 0.3])
def test_reaches_a_moved_goal_without_gross_overshoot(shift):
    t, y = demo()
    d = fit_dmp(t, y)
    g = y[-1] + shift
    _, yy, _, _ = d.rollout(goal=g)
    assert np.allclose(yy[-1], g, atol=0.01)
    # Deviation from the demo stays of the order of the goal shift (no blow-up).
    assert np.abs(yy - y).max() < 2.0 * abs(shift) + 0.02


def test_new_start_and_goal_are_the_ends():
    t, y = demo()
    d = fit_dmp(t, y)
    y0, g = y[0] - 0.1, y[-1] + 0.1
    _, yy, yd, _ = d.rollout(start=y0, goal=g)
    assert np.allclose(yy[0], y0) and np.allclose(yd[0], 0.0)
    assert np.allclose(yy[-1], g, atol=0.01)


def test_joint_with_goal_equal_to_start_keeps_its_shape():
    t, y = demo()
    d = fit_dmp(t, y)
    assert list(d.scale_mode) == [True, True, False]   # joint 3 returns to its start
    _, yy, _, _ = d.rollout()
    assert abs(yy[:, 2].max() - y[:, 2].max()) < 0.01   # the out-and-back bump is reproduced
    # Goal-scaled forcing would vanish (g - y0 = 0) or explode (tiny g - y0): frozen scale does neither.
    _, moved, _, _ = d.rollout(goal=y[-1] + np.array([0.0, 0.0, 0.1]))
    assert np.allclose(moved[-1, 2], y[-1, 2] + 0.1, atol=0.01)
    assert moved[:, 2].max() < y[:, 2].max() + 0.15


def test_longer_duration_is_the_same_path_slower():
    t, y = demo()
    d = fit_dmp(t, y)
    t1, y1, yd1, _ = d.rollout(dt=0.01)
    t2, y2, yd2, _ = d.rollout(duration=2 * d.tau, dt=0.02)
    assert np.allclose(t2, 2 * t1)
    assert np.allclose(y1, y2, atol=1e-9)
    assert np.allclose(yd1, 2 * yd2, atol=1e-9)


def test_any_dt_samples_the_same_trajectory():
    t, y = demo()
    d = fit_dmp(t, y)
    tf, yf, _, _ = d.rollout(dt=0.002)
    tc, yc, _, _ = d.rollout(dt=0.05)
    fine_at_coarse = np.column_stack([np.interp(tc, tf, yf[:, i]) for i in range(3)])
    assert np.abs(yc - fine_at_coarse).max() < 5e-3
    assert tc[-1] == pytest.approx(d.tau)


def test_arrays_round_trip_and_validation():
    t, y = demo()
    d = fit_dmp(t, y)
    d2 = DMP.from_arrays(d.to_arrays())
    assert np.array_equal(d.rollout()[1], d2.rollout()[1])
    bad = d.to_arrays()
    bad['weights'] = bad['weights'].copy()
    bad['weights'][0, 0] = np.nan
    with pytest.raises(ValueError, match='NaN'):
        DMP.from_arrays(bad)
    bad = d.to_arrays()
    bad['goal'] = np.zeros(2)
    with pytest.raises(ValueError, match='goal'):
        DMP.from_arrays(bad)


def test_bad_demos_are_rejected():
    t, y = demo()
    y = y.copy()
    y[10, 1] = np.inf
    with pytest.raises(ValueError, match='NaN or inf'):
        fit_dmp(t, y)
    with pytest.raises(ValueError, match='too short'):
        fit_dmp(t[:5], y[:5], n_basis=10)
    with pytest.raises(ValueError, match='start and goal'):
        fit_dmp(*demo()).rollout(goal=np.zeros(2))


@pytest.mark.parametrize('options', [{}, {'smoothing': 0.2}])
def test_starts_at_rest_without_acceleration_jump_and_ends_converged_at_the_goal(options):
    t, y = demo()
    d = fit_dmp(t, y, **options)
    y0, g = y[0] - 0.1, y[-1] + np.array([0.1, -0.2, 0.05])
    for duration, dt in ((None, None), (2.0, 0.02), (4.5, 0.002)):
        tt, yy, yd, ydd = d.rollout(start=y0, goal=g, duration=duration, dt=dt)
        h = tt[1] - tt[0]
        # Start: the given state, at rest, zero acceleration (no step from the spring term).
        assert np.allclose(yy[0], y0, rtol=0, atol=1e-12) and np.all(yd[0] == 0)
        assert np.abs(ydd[0]).max() < 1e-9
        # The first samples leave as from rest (finite-difference velocity small against the peak).
        assert np.all(np.abs(yy[1] - yy[0]) / h <= 0.05 * np.abs(yd).max(axis=0))
        # End: at the goal, at rest, zero acceleration, also by finite differences of the samples.
        assert np.abs(yy[-1] - g).max() <= SETTLE_POSITION
        assert np.abs(yd[-1]).max() <= SETTLE_VELOCITY and np.abs(ydd[-1]).max() < 1e-3
        assert np.all(np.abs(yy[-1] - yy[-2]) / h <= 0.05 * np.abs(yd).max(axis=0))
        # Converged at the duration (the fit leaves no error state), not by a long settling tail.
        assert tt[-1] <= (duration or d.tau) + 0.05


def test_samples_are_exactly_dt_apart_with_the_duration_rounded_to_a_multiple():
    t, y = demo()
    tt, _, _, _ = fit_dmp(t, y).rollout(duration=1.234, dt=0.05)
    assert np.allclose(np.diff(tt), 0.05, rtol=0, atol=1e-12)
    assert tt[-1] == pytest.approx(1.25)


def test_weights_of_the_old_formulation_are_refused():
    t, y = demo()
    a = fit_dmp(t, y).to_arrays()
    del a['formulation']                  # what a DMP stored before the minimum-jerk reference has
    with pytest.raises(ValueError, match='older formulation'):
        DMP.from_arrays(a)
