"""Minimum-jerk smoothing spline: the low-pass gain of its closed form, rest ends, weights."""
import numpy as np
import pytest

from skillblend_lfd.smoothing import min_jerk_spline


@pytest.mark.parametrize('omega_t', [0.5, 1.0, 1.5])
def test_sinusoid_gain_is_the_sixth_order_low_pass(omega_t):
    """Away from the ends, sum (S - y)^2 + T^6 sum S'''^2 passes sin(omega t) with 1 / (1 + (omega T)^6)."""
    T = 0.25
    omega = omega_t / T
    t = np.arange(0.0, 30.0, 0.005)
    y = np.sin(omega * t)[:, None]
    s = min_jerk_spline(t, y, T)(t)[:, 0]
    mid = (t > 5.0) & (t < 25.0)
    gain = np.sqrt(2.0 * np.mean(s[mid] ** 2))
    assert gain == pytest.approx(1.0 / (1.0 + omega_t ** 6), rel=0.03)


def test_ends_are_the_data_ends_at_rest():
    t = np.linspace(0.0, 2.0, 1001)
    y = np.column_stack([np.sin(3 * t) + 0.3 * t, t ** 2])
    S = min_jerk_spline(t, y, 0.1)
    for x, yx in ((t[0], y[0]), (t[-1], y[-1])):
        assert np.allclose(S(x), yx, atol=1e-12)
        assert np.allclose(S.derivative(1)(x), 0.0, atol=1e-9)
        assert np.allclose(S.derivative(2)(x), 0.0, atol=1e-7)


def test_a_heavier_weight_pulls_the_fit_towards_the_data():
    t = np.linspace(0.0, 3.0, 1501)
    y = (np.abs(t - 1.5) < 0.05).astype(float)[:, None]       # a narrow pulse the smoother flattens
    plain = min_jerk_spline(t, y, 0.2)(t)
    w = np.ones_like(y)
    w[np.abs(t - 1.5) < 0.05] = 1e3
    weighted = min_jerk_spline(t, y, 0.2, weights=w)(t)
    at = np.argmin(np.abs(t - 1.5))
    assert abs(weighted[at, 0] - 1.0) < abs(plain[at, 0] - 1.0) / 2


def test_bad_input_is_rejected():
    t = np.linspace(0, 1, 10)
    with pytest.raises(ValueError, match='time_constant'):
        min_jerk_spline(t, t[:, None], 0.0)
    with pytest.raises(ValueError, match='weights'):
        min_jerk_spline(t, t[:, None], 0.1, weights=-np.ones((10, 1)))


def test_a_time_constant_below_the_sample_spacing_follows_the_data_without_blowing_up():
    t = np.linspace(0.0, 1.0, 51)
    y = np.column_stack([t ** 3 * (10 - 15 * t + 6 * t * t), np.sin(np.pi * t) ** 4])   # at rest at both ends
    s = min_jerk_spline(t, y, 1e-4)(t)
    assert np.abs(s - y).max() < 0.01
