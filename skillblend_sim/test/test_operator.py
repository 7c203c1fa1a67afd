"""The simulated operator's plan, variation, path error and hand, against known geometry and a
point-mass admittance model."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from skillblend_admittance import admittance
from skillblend_admittance.admittance import AdmittanceParams
from skillblend_admittance.ft_filter import FtFilter
from skillblend_sim import operator as op

Q_DOWN = np.array([-np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0])


def line(n=101, start=(0.1, -0.4, 0.4), end=(0.1, -0.4, 0.2), smooth=False):
    s = np.linspace(0, 1, n)[:, None]
    if smooth:  # at rest at both ends, as the cell's paths (and a person's motion) are
        s = s * s * (3 - 2 * s)
    p = np.asarray(start) + s * (np.asarray(end) - np.asarray(start))
    return p, np.tile(Q_DOWN, (n, 1))


def test_nominal_plan_is_uniform_in_index_over_the_duration():
    p, q = line()
    plan = op.GuidePlan(p, q, 4.0)
    assert plan.duration == pytest.approx(4.0, abs=0.003)
    for t in (0.0, 1.0, 2.5, 4.0):
        target, quat = plan.target(t)
        np.testing.assert_allclose(target, p[0] + (t / 4.0) * (p[-1] - p[0]), atol=1e-6)
        np.testing.assert_allclose(np.abs(quat @ Q_DOWN), 1.0, atol=1e-9)
    _, _, v, _, w = plan.target_motion(2.0)
    np.testing.assert_allclose(v, (p[-1] - p[0]) / 4.0, atol=1e-6)
    np.testing.assert_allclose(w, 0.0, atol=1e-9)


def test_speed_factor_and_pauses_set_the_duration():
    p, q = line()
    assert op.GuidePlan(p, q, 4.0, op.Variation(speed_factor=1.25)).duration == pytest.approx(3.2, abs=0.003)
    # A raised-cosine dip of half-width L to a full stop costs exactly L seconds.
    plan = op.GuidePlan(p, q, 4.0, op.Variation(pauses=[(0.5, 0.4)]))
    assert plan.duration == pytest.approx(4.4, abs=0.005)
    centre = 0.5 * 4.0 + 0.2
    _, _, v, _, _ = plan.target_motion(centre, h=0.002)
    assert np.linalg.norm(v) < 1e-3            # stopped at the hesitation's centre
    assert plan.progress(plan.duration) == 1.0


def test_offset_vanishes_at_both_ends_and_peaks_mid_path():
    p, q = line()
    offset = np.array([0.002, 0.0, 0.0])
    plan = op.GuidePlan(p, q, 2.0, op.Variation(offset=offset))
    np.testing.assert_allclose(plan.target(0.0)[0], p[0], atol=1e-12)
    np.testing.assert_allclose(plan.target(2.0)[0], p[-1], atol=1e-9)
    np.testing.assert_allclose(plan.target(1.0)[0], 0.5 * (p[0] + p[-1]) + offset, atol=1e-6)


def test_draw_variation_is_seeded_and_bounded():
    chord = np.array([0.0, 0.0, -0.24])
    a = op.draw_variation(np.random.default_rng(3), chord)
    b = op.draw_variation(np.random.default_rng(3), chord)
    c = op.draw_variation(np.random.default_rng(4), chord)
    assert a.speed_factor == b.speed_factor and np.array_equal(a.offset, b.offset) and a.pauses == b.pauses
    assert a.speed_factor != c.speed_factor
    for seed in range(20):
        v = op.draw_variation(np.random.default_rng(seed), chord)
        assert 0.85 <= v.speed_factor <= 1.15
        assert np.linalg.norm(v.offset) <= 0.002 + 1e-12
        assert abs(v.offset @ chord) < 1e-12     # lateral only
        assert len(v.pauses) <= 2 and all(0.2 <= d <= 0.6 for _, d in v.pauses)


def test_path_errors_known_geometry():
    p, q = line(n=11)
    measured = p + np.array([0.003, 0.0, 0.0])
    tilted = (Rotation.from_rotvec([0.0, 0.0, 0.02]) * Rotation.from_quat(q)).as_quat()
    max_d, rms_d, max_a = op.path_errors(measured, tilted, p, q)
    assert max_d == pytest.approx(0.003) and rms_d == pytest.approx(0.003)
    assert max_a == pytest.approx(0.02)
    # Past the end: distance to the end point; between waypoints: to the segment, not the vertices.
    beyond = np.array([[0.1, -0.4, 0.16], [0.104, -0.4, 0.31]])
    d, _, _ = op.path_errors(beyond, q[:2], p, q)
    assert d == pytest.approx(0.04)


def test_bad_paths_rejected():
    p, q = line()
    with pytest.raises(ValueError, match='n >= 2'):
        op.GuidePlan(p[:1], q[:1], 1.0)
    with pytest.raises(ValueError, match='duration'):
        op.GuidePlan(p, q, 0.0)
    bad = p.copy()
    bad[3, 0] = np.nan
    with pytest.raises(ValueError, match='NaN'):
        op.GuidePlan(bad, q, 1.0)


def test_hand_guides_a_point_mass_admittance_along_the_path():
    """Flange = the compliant frame itself (ideal speedL), filtered by the study's dead band/log law."""
    p, q = line(smooth=True)
    rng = np.random.default_rng(5)
    plan = op.GuidePlan(p, q, 3.0, op.draw_variation(rng, p[-1] - p[0]))
    hand = op.Operator(plan, rng=rng)
    params = AdmittanceParams(use_spring=False)
    state, ft = admittance.reset(), FtFilter()
    pos, rot = p[0].copy(), Rotation.from_quat(q[0])
    dt, t, track, peak = 0.002, 0.0, [], 0.0
    while not hand.done and t < 10.0:
        wrench = hand.step(t, pos, rot.as_quat())
        peak = max(peak, np.linalg.norm(wrench[:3]))
        state, twist = admittance.step(params, state, ft.apply(wrench, rot.as_quat(), dt), wrench, pos,
                                       rot.as_quat(), dt)
        pos = pos + twist[:3] * dt
        rot = Rotation.from_rotvec(twist[3:] * dt) * rot
        track.append((pos.copy(), rot.as_quat()))
        t += dt
    assert hand.done and hand.released_at <= plan.duration + hand.params.settle_time
    np.testing.assert_array_equal(hand.step(t, pos, rot.as_quat()), 0.0)   # let go
    P = np.array([x for x, _ in track])
    Q = np.array([y for _, y in track])
    max_d, _, max_a = op.path_errors(P, Q, p, q)
    assert max_d < 0.004 and max_a < 0.02
    assert np.linalg.norm(P[-1] - p[-1]) < 0.003
    assert 3.0 < peak <= hand.params.max_force     # pushes through the 2.5 N dead band, within a hand's force
