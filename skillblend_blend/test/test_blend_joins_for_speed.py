"""Joins made for speed (retime_skills): shorter, C2, inside the limits and within corner_tolerance.

With retime_skills a jerk-limited join takes the window pair that makes the plan shortest, as
long as its move stays within ``corner_tolerance`` of the path it replaces. The path it replaces
is what the same plan does with no corner cut at all (corner_tolerance 0): the expectations
here come from that plan and the limits alone.
"""
import numpy as np
import pytest

from skillblend_blend.sequencer import SequenceError, SequenceOptions, SkillTrajectory, sequence
from skillblend_blend.time_parameterization import RETIME_JERK, Limits
from skillblend_driver import ur5e

DT = 0.002


def reach(q0, q1, T, name):
    """A slow-ended reach q0 -> q1 in T s (quintic timing: rest at both ends)."""
    t = np.arange(0, T + DT / 2, DT)
    x = t / T
    x = x ** 3 * (10 - 15 * x + 6 * x ** 2)
    return SkillTrajectory(t, q0 + np.outer(x, q1 - q0), None, name, 'dmp')


def reaches():
    """home -> up -> down -> home through free space: two reaches, 0.2 rad apart."""
    a = ur5e.HOME + np.array([0.3, -0.1, 0.0, 0.14, -0.03, -1.2])
    b = a + np.array([0.5, 0.45, 0.43, -0.88, 0.0, 0.36])
    return [reach(a, b, 5.0, 'up'), reach(b + np.array([0.2, -0.1, 0.1, 0.0, 0.1, 0.0]), a, 4.5, 'down')]


def plan(steps, **options):
    return sequence(steps, ur5e.HOME, ur5e.HOME, SequenceOptions(retime_skills=True, **options), DT)


def distance_to(path, q):
    """Largest distance [rad] (max over joints) from a sample of ``q`` to the nearest of ``path``."""
    return max(np.abs(path - x).max(axis=1).min() for x in q[::5])


def test_joins_for_speed_are_shorter_within_the_corner_tolerance():
    steps = reaches()
    exact = plan(steps, corner_tolerance=0.0)
    tolerance = 0.005  # small enough to bind here (at 0.02 the cut is 16 mrad)
    fast = plan(steps, corner_tolerance=tolerance)
    # every junction between the skills and the rest ends is in free space: each is cut
    assert fast.t[-1] < exact.t[-1] - 1.0, (fast.t[-1], exact.t[-1])
    assert plan(steps).t[-1] < fast.t[-1]  # a wider tolerance, a shorter plan
    assert all('off its path' in j.detail for j in fast.junctions if j.method.endswith('jerk_limited'))
    # on the path the exact plan takes, to within the tolerance (plus the step between samples)
    step = np.abs(np.diff(exact.q, axis=0)).max()
    assert distance_to(exact.q, fast.q) <= tolerance + step
    assert distance_to(exact.q, fast.q) > 2 * step  # it did cut the corners
    # C2 and inside the limits: the planning limits, the retimed skills' jerk ceiling
    limits = Limits.ur5e()
    v = np.diff(fast.q, axis=0) / DT
    a = np.diff(v, axis=0) / DT
    assert np.all(np.abs(v) <= limits.velocity * (1 + 1e-6))
    assert np.all(np.abs(a) <= limits.acceleration * 1.02)
    assert np.abs(np.diff(a, axis=0)).max() <= max(RETIME_JERK, limits.jerk.max()) * DT * 1.02
    assert np.allclose(fast.q[0], ur5e.HOME) and np.allclose(fast.q[-1], ur5e.HOME)


def cut_junctions(result):
    return [j for j in result.junctions if 'off its path' in j.detail]


def test_taught_timing_and_steps_with_a_duration_keep_the_fewest_replaced_samples():
    steps = reaches()
    taught = sequence(steps, ur5e.HOME, ur5e.HOME, SequenceOptions(corner_tolerance=0.5), DT)
    np.testing.assert_array_equal(taught.q, sequence(steps, ur5e.HOME, ur5e.HOME, SequenceOptions(), DT).q)
    assert not any('off its path' in j.detail for j in taught.junctions)
    # a step that asked for its duration: the joins next to it replace as little as at taught timing
    steps[0].keep_timing = True
    exact, fast = plan(steps, corner_tolerance=0.0), plan(steps)
    kept = [j for j in fast.junctions if 'up' in (j.before, j.after) and j.method.endswith('jerk_limited')]
    assert kept and all('off its path' not in j.detail for j in kept)
    for j, e in zip(fast.junctions, exact.junctions):
        if j in kept:
            assert j.detail == e.detail and j.duration == e.duration


def test_the_way_into_and_out_of_a_gripper_event_is_not_cut():
    # up (dwell, close) -> down: the arm stops at up's end to grasp; down starts 0.2 rad away.
    # The junctions next to the hold keep the taught rule; only the free-space ones are cut.
    steps = reaches()
    steps[0].dwell, steps[0].gripper = 0.5, 'close'
    exact, fast = plan(steps, corner_tolerance=0.0), plan(steps)
    at_hold = [k for k, j in enumerate(fast.junctions) if 'up rest' in (j.before, j.after)]
    assert len(at_hold) == 2 and fast.junctions[at_hold[1]].method.endswith('jerk_limited')
    for k in at_hold:
        assert fast.junctions[k].detail == exact.junctions[k].detail
    assert {j.index for j in cut_junctions(fast)} == {0, len(fast.junctions) - 1}  # from and to home
    assert fast.t[-1] < exact.t[-1]


def test_where_two_skills_meet_the_corner_is_not_cut():
    # back starts where up ended, as an extraction starts where its insertion ended (at the
    # bottom of the hole, no hold between them), 2 mrad apart as learned skills meet. That
    # junction keeps the taught rule: the plan still goes to the meeting point.
    up = reaches()[0]
    back = reach(up.q[-1] + 0.002, up.q[0], 4.5, 'back')
    fast = plan([up, back])
    meet = [j for j in fast.junctions if (j.before, j.after) == ('up', 'back')]
    assert meet and 'off its path' not in meet[0].detail
    # the plan reaches the turning point: as near as the uncut plan does
    exact = plan([up, back], corner_tolerance=0.0)
    assert np.abs(fast.q - up.q[-1]).max(axis=1).min() <= np.abs(exact.q - up.q[-1]).max(axis=1).min() + 1e-9
    assert cut_junctions(fast)  # the transfers from and to home are still cut


def test_bad_corner_tolerance():
    with pytest.raises(SequenceError, match='corner_tolerance'):
        plan(reaches(), corner_tolerance=-0.01)
    with pytest.raises(SequenceError, match='corner_tolerance'):
        plan(reaches(), corner_tolerance=float('nan'))
