"""GMR-tolerance gap closing never widens a gap, keeps samples outside the window bit-identical,
and stays inside the chi-square tube."""
import numpy as np
import pytest
from scipy.stats import chi2

from skillblend_blend.gmr_tolerance import close_gap


def skill(n=400, sigma=0.01, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, n)[:, None]
    q = np.sin(t * np.arange(1, 7))
    A = rng.normal(size=(n, 6, 6)) * sigma
    cov = A @ np.transpose(A, (0, 2, 1)) + sigma ** 2 * np.eye(6)
    return q, cov


@pytest.mark.parametrize('at', ['end', 'start'])
@pytest.mark.parametrize('scale', [0.001, 0.01, 0.1, 1.0])
def test_gap_never_widens_and_rest_untouched(at, scale):
    q, cov = skill()
    end = -1 if at == 'end' else 0
    rng = np.random.default_rng(1)
    for _ in range(5):
        target = q[end] + rng.normal(size=6) * scale
        r = close_gap(q, cov, target, at, window=100)
        assert r.gap_after <= r.gap_before + 1e-15
        assert r.gap_after == pytest.approx(np.linalg.norm(target - r.q[end]))
        outside = slice(0, len(q) - 100) if at == 'end' else slice(100, None)
        assert np.array_equal(r.q[outside], q[outside])
        # inside each sample's own 95 % tube
        d = r.q - q
        m2 = np.einsum('ki,kij,kj->k', d, np.linalg.inv(cov), d)
        assert np.all(m2 <= chi2.ppf(0.95, 1) * (1 + 1e-9))  # a move along one direction: 1 dof
        # smooth: no step larger than the skill's own plus the ramp's (max slope 15/8 of alpha*gap per window)
        step = np.abs(np.diff(d, axis=0)).max()
        assert step <= 15 / 8 * r.alpha * np.abs(target - q[end]).max() / 100 * 1.01 + 1e-15


def test_small_gap_is_closed_completely():
    q, cov = skill(sigma=0.05)
    target = q[-1] + 0.001
    r = close_gap(q, cov, target, 'end')
    assert r.alpha == 1.0 and r.gap_after == pytest.approx(0.0, abs=1e-12)


def test_shape_errors():
    q, cov = skill()
    with pytest.raises(ValueError, match='covariance'):
        close_gap(q, cov[:-1], q[-1], 'end')
    with pytest.raises(ValueError):
        close_gap(q, cov, q[-1], 'middle')


def test_a_move_along_one_joint_stays_inside_the_stated_95_percent():
    # Σ = σ² I and a gap along joint 0 only: the demonstrations put 95 % of their samples within
    # 1.96 σ of the mean along that joint (normal quantile), so no sample may move further.
    # The old bound, χ²(0.95, dof = 6) = 12.59, let it move 3.55 σ (99.96 %).
    n, sigma = 300, 0.01
    q = np.zeros((n, 6))
    cov = np.tile(np.eye(6) * sigma ** 2, (n, 1, 1))
    target = np.zeros(6)
    target[0] = 10 * sigma
    r = close_gap(q, cov, target, 'end', window=100, confidence=0.95)
    assert np.abs(r.q[:, 0]).max() / sigma == pytest.approx(1.959964, rel=1e-6)
    assert np.abs(r.q[:, 1:]).max() == 0.0
    assert r.gap_after < r.gap_before
    # the stated confidence is what is used: 99 % -> 2.576 σ
    r99 = close_gap(q, cov, target, 'end', window=100, confidence=0.99)
    assert np.abs(r99.q[:, 0]).max() / sigma == pytest.approx(2.575829, rel=1e-6)
