"""LSPB: exact closed-form cases, continuity of position and velocity, via-point tolerance, limits."""
import numpy as np
import pytest

from skillblend_blend.lspb import BlendError, junction_blend, lspb
from skillblend_blend.metrics import derivatives
from skillblend_blend.time_parameterization import Limits

DT = 0.002
#: The reference study's planning scales (velocity 0.5, acceleration 0.3 of the UR5e limits).
STUDY = Limits.ur5e(0.5, 0.3)


def test_single_via_matches_textbook_parabolic_blend():
    # Rest -> via -> rest is only reachable with the end blends; check the classic interior blend:
    # constant segment velocities u0, u1 and a = (u1 - u0) / tb at the via, deviation a tb^2 / 8.
    knots = np.array([[0.0], [1.0], [1.5]])
    tau = np.array([0.0, 1.0, 2.0])
    tb = np.array([0.2, 0.4, 0.2])
    b = lspb(knots, tau, [1.0], [0.5], tb, DT)
    # End velocities equal the segment velocities here, so the end blends are idle.
    assert np.allclose(b.segment_velocities[:, 0], [1.0, 0.5])
    assert b.accelerations[1, 0] == pytest.approx((0.5 - 1.0) / 0.4)
    assert b.via_deviation[0] == pytest.approx(abs(b.accelerations[1, 0]) * 0.4 ** 2 / 8, rel=1e-9)
    assert b.q[0, 0] == 0.0 and b.q[-1, 0] == 1.5


def test_ends_match_neighbour_position_and_velocity():
    rng = np.random.default_rng(3)
    knots = rng.uniform(-1, 1, (4, 6))
    tau = np.array([0.0, 0.4, 0.9, 1.3])
    v0, v1 = rng.uniform(-0.5, 0.5, 6), rng.uniform(-0.5, 0.5, 6)
    b = lspb(knots, tau, v0, v1, np.array([0.1, 0.3, 0.3, 0.1]), DT)
    # first and last interval velocities: the end velocities plus half a sample of the end blends
    v = np.diff(b.q[[0, 1, -2, -1]], axis=0)[[0, 2]] / DT
    assert np.allclose(v[0], v0 + b.accelerations[0] * DT / 2) and np.allclose(v[1], v1 - b.accelerations[-1] * DT / 2)
    assert np.allclose(b.q[0], knots[0]) and np.allclose(b.q[-1], knots[-1])
    # Continuity: no sample-to-sample velocity change bigger than the largest blend acceleration allows.
    qd, _, _ = derivatives(b.t, b.q)
    assert np.abs(np.diff(qd, axis=0)).max() <= np.abs(b.accelerations).max() * DT * (1 + 1e-6)
    # Via points within the closed-form tolerance |a| tb^2 / 8.
    assert np.all(b.via_deviation <= np.abs(b.accelerations[1:-1]).max(axis=1) * 0.3 ** 2 / 8 + 1e-12)


def test_overlapping_blends_are_rejected():
    with pytest.raises(BlendError, match='overlap'):
        lspb(np.zeros((3, 1)), [0.0, 0.1, 0.2], [0.0], [0.0], [0.1, 0.2, 0.1], DT)


def two_skills(gap):
    t = np.arange(0, 1.0, DT)[:, None]
    w = np.array([1.0, 2.0, 1.5, 0.5, 1.0, 2.0])
    a = 0.3 * np.sin(t * w)
    b = a[-1] + gap + 0.2 * (np.sin(t * w + 0.3) - np.sin(0.3))
    return a, b


@pytest.mark.parametrize('gap', [np.zeros(6), np.array([0.03, -0.02, 0.05, 0.0, 0.01, -0.04])])
def test_junction_is_continuous_and_inside_limits(gap):
    a, b = two_skills(gap)
    limits = STUDY
    jb = junction_blend(a, b, DT, 20, limits)
    joined = jb.splice(a, b)
    n_keep = jb.n_keep_before
    # untouched outside the windows
    assert np.array_equal(joined[:n_keep], a[:n_keep])
    tail = len(b) - jb.n_skip_after
    assert np.array_equal(joined[-tail:], b[jb.n_skip_after:])
    t = np.arange(len(joined)) * DT
    qd, qdd, _ = derivatives(t, joined)
    # position continuity: steps never larger than the velocity limit allows
    assert np.all(np.abs(np.diff(joined, axis=0)) <= limits.velocity * DT + 1e-12)
    # velocity continuity: each step changes velocity by at most amax dt (plus the skills' own curvature)
    skill_acc = 0.3 * 4 + 0.2 * 4
    assert np.abs(np.diff(qd, axis=0)).max() <= max(limits.acceleration.max(), skill_acc) * DT * (1 + 1e-6)
    assert np.all(np.abs(qdd) <= limits.acceleration * (1 + 1e-3))
    # passes near the via points (junction end and start) within the closed-form parabola deviation
    tb = jb.blend.blend_durations[1:-1]
    acc = np.abs(jb.blend.accelerations[1:-1]).max(axis=1)
    assert np.all(jb.blend.via_deviation <= acc * tb ** 2 / 8 + 1e-12)


def test_rest_point_to_skill():
    a, b = two_skills(np.zeros(6))
    rest = (b[0] - 0.02)[None, :]
    jb = junction_blend(rest, b, DT, 20, STUDY)
    assert np.allclose(jb.blend.q[0], rest[0])
    assert np.allclose((jb.blend.q[1] - jb.blend.q[0]) / DT, jb.blend.accelerations[0] * DT / 2)


def test_time_parameterised_gap_segment_is_the_shortest_that_fits():
    # A gap whose segment must be longer than its velocity bound (acceleration-limited): the gap
    # segment found (growth, then bisection) fits, and one sample shorter exceeds a limit.
    from skillblend_blend.lspb import _choose_blends, _limit_problem
    a, b = two_skills(np.array([0.12, -0.05, 0.1, 0.0, 0.02, -0.1]))
    limits = STUDY
    jb = junction_blend(a, b, DT, 20, limits)
    w, tau = jb.window, jb.blend.knot_times
    assert len(tau) == 4 and _limit_problem(jb.blend, limits, DT) is None  # [window, gap, window]
    assert tau[2] - tau[1] > np.abs(b[0] - a[-1]).max() / limits.velocity.max() + DT  # not velocity-bound
    shorter = tau.copy()
    shorter[2:] -= DT
    v0, v1 = (a[-1 - w] - a[-2 - w]) / DT, (b[w + 1] - b[w]) / DT
    try:
        blend = lspb(jb.blend.knots, shorter, v0, v1, _choose_blends(np.diff(shorter), 0.25), DT)
        assert _limit_problem(blend, limits, DT) is not None, 'one sample shorter also fits'
    except BlendError:
        pass  # one sample shorter cannot even be built


def test_corner_cutting_at_the_via_points_is_bounded():
    # Skills that meet with different velocities: the via point (the junction) is cut by
    # |a| tb^2 / 8; unbounded before the fix (via_deviation was computed and never checked).
    t = np.arange(0, 1.0, DT)[:, None]
    a = 0.3 * t * np.ones((1, 6))
    b = a[-1] + 0.1 * t * np.ones((1, 6))
    limits = STUDY
    free = junction_blend(a, b, DT, 40, limits)
    assert free.blend.via_deviation.max() > 2e-3  # what the unbounded blend cuts
    bounded = junction_blend(a, b, DT, 40, limits, via_tolerance=2e-3)
    assert bounded.blend.via_deviation.max() <= 2e-3
    # with a GMR covariance at the via: inside its 95 % band along the offset (1.96 sigma)
    sigma = 3e-3
    cov = np.eye(6) * sigma ** 2
    tube = junction_blend(a, b, DT, 40, limits, via_covariance=(cov, None))
    off = tube.blend.via_offset[0]
    assert np.sqrt(off @ off) / sigma <= 1.96 * (1 + 1e-6)
    with pytest.raises(BlendError, match='corner cutting|acceleration'):
        junction_blend(a, b, DT, 40, limits, via_tolerance=1e-7, max_window_factor=1)
