"""Sequencer on synthetic skills: continuity, limits, baseline, gripper events at rest, bad input."""
import numpy as np
import pytest

from skillblend_blend.metrics import compute_metrics, derivatives
from skillblend_blend.sequencer import SequenceError, SequenceOptions, SkillTrajectory, sequence
from skillblend_blend.time_parameterization import Limits
from skillblend_driver import ur5e

DT = 0.002


def reach(q0, q1, T, moving_ends=False):
    """Smooth reach q0 -> q1 in T s; moving_ends cuts the idle ends (trimmed demo)."""
    t = np.arange(0, T + DT / 2, DT)
    s = t / T
    if moving_ends:
        s = 0.25 + 0.5 * s
    x = (s - np.sin(2 * np.pi * s) / (2 * np.pi))
    x = (x - x[0]) / (x[-1] - x[0])
    return t, q0 + x[:, None] * (q1 - q0)


def skills(moving_ends, with_cov=False):
    a = ur5e.HOME + np.array([0.3, -0.1, 0.0, 0.14, -0.03, -1.2])
    b = a + np.array([0.5, 0.45, 0.43, -0.88, 0.0, 0.36])
    c = b + 0.05  # a small gap to the next skill
    out = []
    for (q0, q1, T, name) in ((a, b, 3.0, 'up'), (c, a + 0.02, 2.0, 'down')):
        t, q = reach(q0, q1, T, moving_ends)
        cov = np.tile(np.eye(6) * 1e-3, (len(t), 1, 1)) if with_cov else None
        out.append(SkillTrajectory(t, q, cov, name, 'gmr' if with_cov else 'dmp'))
    return out


@pytest.mark.parametrize('moving_ends', [False, True])
@pytest.mark.parametrize('with_cov', [False, True])
def test_blended_is_continuous_inside_limits_and_baseline_jumps(moving_ends, with_cov):
    steps = skills(moving_ends, with_cov)
    r = sequence(steps, ur5e.HOME, ur5e.HOME, SequenceOptions(), DT)
    limits = Limits.ur5e()
    m = compute_metrics(r.t, r.q)
    mp = compute_metrics(r.plain_t, r.plain_q)
    assert np.allclose(r.q[0], ur5e.HOME) and np.allclose(r.q[-1], ur5e.HOME)
    assert np.allclose(r.plain_q[0], ur5e.HOME) and np.allclose(r.plain_q[-1], ur5e.HOME)
    # no velocity jump: at most one sample at the acceleration limit per joint
    assert m.max_velocity_jump <= np.linalg.norm(limits.acceleration) * DT * 1.01
    assert np.all(ur5e.within_position_limits(r.q))
    # the transfers and blends stay inside the scaled limits; the skills themselves are slow here
    assert np.all(m.peak_velocity <= limits.velocity * (1 + 1e-3))
    assert np.all(m.peak_acceleration <= limits.acceleration * (1 + 1e-3))
    if moving_ends:
        # the baseline stops dead where a trimmed skill is still moving
        assert mp.max_velocity_jump > 5 * m.max_velocity_jump
    methods = [j.method for j in r.junctions]
    assert all(m.endswith('jerk_limited') or m.endswith('none') for m in methods), methods
    if with_cov:
        # a skill end in motion is bent toward its neighbour; one at rest is not (the join is a
        # rest-to-rest move there whatever its end point, bending would only add jerk)
        assert any(x.startswith('gmr_tolerance+') for x in methods) == moving_ends, methods
    assert all(j.residual <= j.gap + 1e-12 for j in r.junctions)


def test_gripper_events_are_at_rest():
    steps = skills(True)
    steps[0].gripper = 'close'
    steps[0].dwell = 0.5
    r = sequence(steps, ur5e.HOME, None, SequenceOptions(), DT)
    assert [e.action for e in r.events] == ['close']
    e = r.events[0]
    qd, _, _ = derivatives(r.t, r.q)
    assert np.allclose(qd[e.index - 1], 0, atol=1e-9) or np.allclose(qd[e.index], 0, atol=1e-9)
    assert np.allclose(r.q[e.index:e.index + int(0.5 / DT) - 40], r.q[e.index])  # dwell hold (minus a window)
    assert e.time == pytest.approx(e.index * DT)
    assert len(r.plain_events) == 1
    # ends at rest at the last skill's configuration
    assert np.allclose(r.q[-1], steps[-1].q[-1])
    assert np.all(np.abs(qd[-1]) <= Limits.ur5e().acceleration * DT)  # stopping: one sample of deceleration


def test_all_flags_off_is_the_plain_concatenation():
    off = SequenceOptions(parabolic_blend=False, gmr_tolerance=False, qp_transition=False, time_parameterize=False)
    r = sequence(skills(False, with_cov=True), ur5e.HOME, ur5e.HOME, off, DT)
    assert r.q.shape == r.plain_q.shape
    np.testing.assert_allclose(r.q, r.plain_q, atol=1e-12)


def test_bad_options_and_input():
    with pytest.raises(SequenceError, match='velocity_scale'):
        sequence(skills(False), ur5e.HOME, None, SequenceOptions(velocity_scale=2.0))
    with pytest.raises(SequenceError, match='no steps'):
        sequence([], ur5e.HOME)
    with pytest.raises(SequenceError, match='6 values'):
        sequence(skills(False), ur5e.HOME[:5])
    bad = skills(False)
    bad[0].q[10, 2] = np.nan
    with pytest.raises(SequenceError, match='NaN'):
        sequence(bad, ur5e.HOME)


def smooth_skills(moving_ends):
    """Two reaches whose own jerk (d 4 pi^2 / T^3 <= 0.4 rad/s^3) is below the default jerk limit."""
    a = ur5e.HOME + np.array([0.3, -0.1, 0.0, 0.14, -0.03, -1.2])
    b = a + np.array([0.5, 0.45, 0.43, -0.88, 0.0, 0.36])
    out = []
    for (q0, q1, T, name) in ((a, b, 5.0, 'up'), (b + 0.03, a + 0.02, 4.5, 'down')):
        t, q = reach(q0, q1, T, moving_ends)
        out.append(SkillTrajectory(t, q, None, name, 'dmp'))
    return out


@pytest.mark.parametrize('join', ['jerk_limited', 'qp_tube'])
@pytest.mark.parametrize('moving_ends', [False, True])
@pytest.mark.parametrize('join_window', [0, 20])
def test_every_junction_is_c2_and_jerk_limited(moving_ends, join_window, join):
    # home -> up (dwell, close) -> down (open) -> home: transfers, a stop, a dwell, a start from
    # rest and gripper events, by Ruckig and by the QP. Expectations from the limits alone:
    # the second differences change by at most j dt per sample, and no sample exceeds v, a, j.
    steps = smooth_skills(moving_ends)
    steps[0].dwell, steps[0].gripper = 0.5, 'close'
    steps[1].gripper = 'open'
    r = sequence(steps, ur5e.HOME, ur5e.HOME, SequenceOptions(blend_window=join_window, join=join), DT)
    limits = Limits.ur5e()
    qd = np.diff(r.q, axis=0) / DT
    qdd = np.diff(qd, axis=0) / DT
    qddd = np.diff(qdd, axis=0) / DT
    assert np.all(ur5e.within_position_limits(r.q))
    assert np.all(np.abs(qd) <= limits.velocity * (1 + 1e-6))
    assert np.all(np.abs(qdd) <= limits.acceleration * (1 + 1e-3))
    # q̈ continuous: its largest sample-to-sample change is the jerk limit times dt (seams included)
    assert np.all(np.abs(np.diff(qdd, axis=0)) <= limits.jerk * DT * 1.05)
    assert np.all(np.abs(qddd) <= limits.jerk * 1.05)
    # at rest where the events are: a jerk-limited arrival ends with |v| <= j dt^2 and
    # |a| <= j dt on its last interval
    for e in r.events:
        assert np.all(np.abs(qd[e.index - 1]) <= limits.jerk * DT ** 2)
        assert np.all(np.abs(qdd[e.index - 2]) <= limits.jerk * DT * 1.01)
    assert [j.method for j in r.junctions].count(join) >= 3


def test_without_time_parameterisation_bridges_take_at_least_the_baseline_time():
    from skillblend_blend.jerk_limited import rest_to_rest
    steps = skills(True)
    fast = sequence(steps, ur5e.HOME, ur5e.HOME, SequenceOptions(), DT)
    slow = sequence(steps, ur5e.HOME, ur5e.HOME, SequenceOptions(time_parameterize=False), DT)
    limits = Limits.ur5e()
    for j_fast, j_slow in zip(fast.junctions, slow.junctions):
        if j_slow.method.endswith('jerk_limited'):
            # the rest-to-rest move over the same residual gap (the baseline's move) is the floor
            assert j_slow.duration >= j_fast.duration - 1e-9
    first = slow.junctions[0]
    floor = rest_to_rest(ur5e.HOME, steps[0].q[0], limits, DT).duration
    assert first.duration >= floor - 1e-9
    assert slow.t[-1] >= fast.t[-1]


def test_core_imports_without_rclpy():
    import subprocess
    import sys
    code = ('import sys, skillblend_blend.sequencer, skillblend_blend.plots; '
            'assert "rclpy" not in sys.modules, "core imported rclpy"')
    assert subprocess.run([sys.executable, '-c', code]).returncode == 0


def test_large_gaps_without_qp_blend_the_transfer_ends_inside_the_limits():
    # Trimmed skills start and end moving; the gaps (0.8 rad from home) are far above the LSPB
    # gap, and QP is off: the transfer must still join both skills without a velocity jump.
    opts = SequenceOptions(parabolic_blend=True, gmr_tolerance=False, qp_transition=False, time_parameterize=True,
                           join='lspb', velocity_scale=0.5, acceleration_scale=0.3)
    r = sequence(skills(moving_ends=True), ur5e.HOME, ur5e.HOME, opts, DT)
    limits = Limits.ur5e(0.5, 0.3)
    qd, qdd, _ = derivatives(r.t, r.q)
    assert np.all(np.abs(qd) <= limits.velocity * 1.02)
    assert np.all(np.abs(qdd) <= limits.acceleration * 1.02)
    assert any(j.method == 'lspb+trapezoid' for j in r.junctions)
    # the baseline (plain concatenation) of the same request does jump
    pqd, pqdd, _ = derivatives(r.plain_t, r.plain_q)
    assert np.abs(pqdd).max() > 1.5 * limits.acceleration.max()


def test_a_blended_plan_outside_the_ur5e_limits_is_refused_not_returned():
    # A skill that starts and ends at rest (every junction can be closed) but runs 6x its taught
    # speed in the middle: 3.5 rad/s on wrist 1, above the UR5e's pi rad/s.
    taught = skills(False)[0]
    fast = SkillTrajectory(taught.t / 6.0, taught.q, None, 'too_fast', 'dmp')
    opts = SequenceOptions(parabolic_blend=True, gmr_tolerance=False, qp_transition=False, time_parameterize=True)
    with pytest.raises(SequenceError, match='exceeds the UR5e velocity limit'):
        sequence([fast], taught.q[0], None, opts, DT)
    sequence([taught], taught.q[0], None, opts, DT)  # the same skill at its taught speed is accepted


def test_the_study_lspb_join_stays_selectable():
    steps = skills(True)
    r = sequence(steps, ur5e.HOME, ur5e.HOME, SequenceOptions(join='lspb', velocity_scale=0.5,
                                                                acceleration_scale=0.3), DT)
    methods = [j.method for j in r.junctions]
    assert any('lspb' in m or 'qp_transition' in m for m in methods), methods
    with pytest.raises(SequenceError, match='join'):
        sequence(steps, ur5e.HOME, None, SequenceOptions(join='cubic'))


def slow_ended_skills():
    """smooth_skills' reaches with a twice-warped quintic timing: slow at both ends, fast in the
    middle (like a taught demo), so the taught timing is well below its own peaks elsewhere."""
    out = []
    for sk in smooth_skills(False):
        x = sk.t / sk.t[-1]
        for _ in range(3):
            x = x ** 3 * (10 - 15 * x + 6 * x ** 2)
        out.append(SkillTrajectory(sk.t, sk.q[0] + np.outer(x, sk.q[-1] - sk.q[0]), None, sk.name, 'dmp'))
    return out


def test_retimed_skills_stay_on_their_path_and_are_faster():
    # retimed under each skill's own peak |qdd| and jerk: faster where it was slow
    steps = slow_ended_skills()
    taught = sequence(steps, ur5e.HOME, ur5e.HOME, SequenceOptions(), DT)
    fast = sequence(steps, ur5e.HOME, ur5e.HOME, SequenceOptions(retime_skills=True), DT)
    assert fast.t[-1] < taught.t[-1] - 2.0
    m, mt = compute_metrics(fast.t, fast.q, rate=50.0), compute_metrics(taught.t, taught.q, rate=50.0)
    assert m.peak_acceleration.max() <= mt.peak_acceleration.max() * 1.01
    # a skill already as fast as its own peaks allow keeps its taught timing (never slower)
    smooth = smooth_skills(False)
    same = sequence(smooth, ur5e.HOME, ur5e.HOME, SequenceOptions(retime_skills=True), DT)
    assert same.t[-1] <= sequence(smooth, ur5e.HOME, ur5e.HOME, SequenceOptions(), DT).t[-1]
    limits = Limits.ur5e()
    qd = np.diff(fast.q, axis=0) / DT
    assert np.all(np.abs(qd) <= limits.velocity * (1 + 1e-6))
    # no sample accelerates harder than the taught plan's hardest (its skills' own peak)
    taught_peak = np.abs(np.diff(taught.q, n=2, axis=0)).max() / DT ** 2
    assert np.abs(np.diff(qd, axis=0) / DT).max() <= taught_peak * (1 + 1e-3)
    # a step with a duration keeps its timing
    steps[0].keep_timing = True
    kept = sequence(steps, ur5e.HOME, ur5e.HOME, SequenceOptions(retime_skills=True), DT)
    assert fast.t[-1] < kept.t[-1] < taught.t[-1]


@pytest.mark.parametrize('stop', [0.97, 0.995])
def test_each_executed_part_passes_the_driver_check_when_a_skill_stops_within_a_sample(stop):
    # A skill cut short of its end with its last sample repeated: zero last velocity, but it
    # is still decelerating. Taken for a rest end, the part before the gripper event reached
    # the driver with an acceleration step into the hold (refused: jerk limit exceeded at the
    # end), or the plan was refused; it must be brought to rest by a jerk-limited move.
    from skillblend_driver.trajectory_check import check_trajectory
    a = ur5e.HOME + np.array([0.3, -0.1, 0.0, 0.14, -0.03, -0.5])
    b = a + np.array([0.4, 0.3, 0.3, -0.6, 0.0, 0.3])
    t = np.arange(0, 2.0 + DT / 2, DT)
    s = t / t[-1]
    x = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
    n = int(stop * len(t))
    q = a + np.outer(x[:n], b - a)
    q = np.vstack([q, q[-1:]])
    back = q[-1] + np.outer(x, a - q[-1])
    steps = [SkillTrajectory(np.arange(len(q)) * DT, q, name='reach', gripper='close'),
             SkillTrajectory(t, back, name='back')]
    r = sequence(steps, a, a, SequenceOptions(), DT)
    assert r.junctions[1].method == 'jerk_limited'
    parts = r.segments()
    assert len(parts) == 2 and parts[0][1] == r.events[0].index
    for first, last in parts:
        ts, qs = r.t[first:last + 1] - r.t[first], r.q[first:last + 1]
        # what the blend node sends: positions and central-difference velocities every dt
        check_trajectory(ur5e.JOINT_NAMES, ts, qs, np.gradient(qs, ts, axis=0), current_q=qs[0])
        qd, qdd, _ = derivatives(ts, qs)
        for end in (0, -1):
            assert np.abs(qd[end]).max() < 1e-4 and np.abs(qdd[end]).max() < 0.01


def test_gmr_ends_at_rest_are_not_bent():
    # Skills ending and starting at rest (as the learned ones do): bending them inside Σ(t)
    # added jerk without shortening anything (real object-B GMR plan: RMS jerk 3.8 vs 1.8 rad/s^3).
    steps = skills(False, with_cov=True)
    r = sequence(steps, ur5e.HOME, ur5e.HOME, SequenceOptions(), DT)
    m, mp = compute_metrics(r.t, r.q, rate=50.0), compute_metrics(r.plain_t, r.plain_q, rate=50.0)
    assert not any(j.method.startswith('gmr_tolerance+') for j in r.junctions)
    assert m.rms_jerk <= mp.rms_jerk * 1.01 and m.duration <= mp.duration + DT
