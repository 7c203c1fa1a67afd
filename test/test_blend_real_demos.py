"""Real object-B demos through the lfd and blend nodes: home -> Up_B (dwell 1, close) -> Down_B ->
Up_B (dwell 1, open) -> Down_B -> home, DMP-only, GMR-only and mixed, against plain concatenation.

Targets of issue 12, at default options (every join on, jerk-limited), figures of the planned
trajectory at 50 Hz (the node's metrics, checked here against the returned points):
- peak |q̈| <= 1.8 rad/s^2 and RMS ||jerk|| <= 3.2 rad/s^3;
- no velocity or acceleration jump: each joint's largest velocity change between the samples
  the driver streams (every 2 ms) is at most one step at that peak acceleration, and the peak
  jerk at most the skills' own (or the planning limit, whichever is higher);
- no longer than the plain concatenation (jerk-limited rest-to-rest moves under the same limits);
- every streamed sample inside the UR5e limits;
- with retime_skills (each skill under its own peak |q̈| and its 50 Hz peak jerk capped at
  RETIME_JERK, each free-space join where it makes the plan shortest, within the corner
  tolerance): the same smoothness targets; every retimed skill at most RETIME_RATIO (the
  issue's 0.75) of its taught duration, on its path (1e-3 rad); the whole plan, dwells
  included, at most RETIME_RATIO of the taught timing's (measured 0.69).
"""
import subprocess

import numpy as np
import pytest
from ros_testing import ROOT, call_service, streamed_trajectory

from skillblend_blend.retime import retime
from skillblend_blend.sequencer import SequenceOptions, retime_limits
from skillblend_blend.time_parameterization import Limits
from skillblend_driver import ur5e
from skillblend_driver.conversions import joint_trajectory_to_arrays
from skillblend_msgs.msg import BlendOptions

#: every joining method on (all flags false means plain concatenation)
FULL_OPTIONS = dict(parabolic_blend=True, gmr_tolerance=True, qp_transition=True, time_parameterize=True)

pytestmark = pytest.mark.integration
DT = 0.002
TASK = [('Up_B', 1.0, 'close'), ('Down_B', 0.0, ''), ('Up_B', 1.0, 'open'), ('Down_B', 0.0, '')]
PLANS = {
    'dmp': ['dmp', 'dmp', 'dmp', 'dmp'],
    'gmr': ['gmr', 'gmr', 'gmr', 'gmr'],
    'mixed': ['dmp', 'gmr', 'gmr', 'dmp'],
}
PEAK_ACCELERATION, RMS_JERK, RETIME_RATIO = 1.8, 3.2, 0.75


def peak_jerk_50hz(q):
    return np.abs(np.diff(q[::10], n=3, axis=0)).max() / 0.02 ** 3


def test_object_b_sequence(shared_demos, tmp_path, launch_node, ros_node):
    from skillblend_msgs.msg import SkillStep
    from skillblend_msgs.srv import GenerateSkill, LearnSkill, SequenceSkills
    data = tmp_path / 'data'
    exe = ROOT / 'install' / 'skillblend_lfd' / 'lib' / 'skillblend_lfd' / 'skillblend-import'
    for skill in ('Up_B', 'Down_B'):
        out = subprocess.run([str(exe), str(shared_demos / skill), str(data)], capture_output=True, text=True)
        assert out.returncode == 0, out.stderr
    launch_node('skillblend_lfd', 'lfd', {'skill_dir': str(tmp_path / 'skills'), 'data_dir': str(data)})
    launch_node('skillblend_blend', 'blend')
    learn = ros_node.create_client(LearnSkill, '/lfd/learn_skill')
    gen = ros_node.create_client(GenerateSkill, '/lfd/generate_skill')
    seq = ros_node.create_client(SequenceSkills, '/blend/sequence_skills')
    own_jerk, taught = {}, {}
    for skill in ('Up_B', 'Down_B'):
        for method in ('dmp', 'gmr'):
            r = call_service(ros_node, learn, LearnSkill.Request(skill=skill, method=method, demos=[skill],
                                                                 trim_idle=True), 180)
            assert r.success, r.message
            g = call_service(ros_node, gen, GenerateSkill.Request(skill=skill, method=method, dt=DT), 60)
            q = joint_trajectory_to_arrays(g.trajectory)[1]
            own_jerk[skill, method] = peak_jerk_50hz(q)
            taught[skill, method] = q
    limits = Limits.ur5e()
    failures = []
    # each skill as the sequencer retimes it: at most RETIME_RATIO of its taught duration
    for (skill, method), q in taught.items():
        fast, _ = retime(q, DT, retime_limits(q, DT, limits, SequenceOptions()))
        ratio = (len(fast) - 1) / (len(q) - 1)
        print(f'{skill} {method}: retimed {ratio:.3f} x its taught {(len(q) - 1) * DT:.2f} s')
        if ratio > RETIME_RATIO:
            failures.append(f'{skill} {method}: retimed {ratio:.3f} x its taught duration (> {RETIME_RATIO})')
        assert max(np.min(np.abs(q - x).max(axis=1)) for x in fast[::25]) <= 1e-3  # on its path
    print(f'\n{"plan":6s} {"":8s} {"duration":>9s} {"peak|qdd|":>10s} {"rms jerk":>9s} {"max dv":>8s}')
    for plan, methods in PLANS.items():
        steps = [SkillStep(skill=s, method=m, dwell=d, gripper=g) for (s, d, g), m in zip(TASK, methods)]
        results = {}
        for label, fast_skills in (('blended', False), ('retimed', True)):
            req = SequenceSkills.Request(steps=steps, start_configuration=ur5e.HOME.tolist(),
                                         end_configuration=ur5e.HOME.tolist(),
                                         options=BlendOptions(retime_skills=fast_skills, **FULL_OPTIONS))
            res = call_service(ros_node, seq, req, 180)
            if not res.success:
                failures.append(f'{plan} {label}: {res.message}')
                continue
            results[label] = res
        if 'blended' not in results:
            continue
        p = results['blended'].unblended_metrics
        print(f'{plan:6s} {"plain":8s} {p.duration:9.3f} {max(p.peak_acceleration):10.3f} {p.rms_jerk:9.3f} '
              f'{p.max_velocity_jump:8.4f}')
        skill_jerk = max(own_jerk[s, m] for (s, _, _), m in zip(TASK, methods))
        for label, res in results.items():
            b = res.metrics
            print(f'{plan:6s} {label:8s} {b.duration:9.3f} {max(b.peak_acceleration):10.3f} {b.rms_jerk:9.3f} '
                  f'{b.max_velocity_jump:8.4f}')
            # what the driver streams: its interpolation of the returned (10 ms) points, every 2 ms
            t, q = streamed_trajectory(res.trajectory, DT)
            v = np.diff(q, axis=0) / np.diff(t)[:, None]
            a = np.diff(v, axis=0) / DT
            assert np.all(ur5e.within_position_limits(q))
            assert np.all(np.abs(v) <= ur5e.VELOCITY_LIMITS)
            assert np.all(np.abs(a) <= ur5e.ACCELERATION_LIMITS)
            # the node's 50 Hz figures are those of the returned points
            assert max(b.peak_acceleration) == pytest.approx(
                np.abs(np.diff(q[::10], n=2, axis=0)).max() / 0.02 ** 2, rel=0.05, abs=0.02)
            name = f'{plan} {label}'
            if max(b.peak_acceleration) > PEAK_ACCELERATION:
                failures.append(f'{name}: peak |qdd| {max(b.peak_acceleration):.2f} > {PEAK_ACCELERATION} rad/s^2')
            if b.rms_jerk > RMS_JERK:
                failures.append(f'{name}: RMS jerk {b.rms_jerk:.2f} > {RMS_JERK} rad/s^3')
            if np.abs(a).max() > PEAK_ACCELERATION:
                failures.append(f'{name}: velocity jump, {np.abs(a).max() * DT:.4f} rad/s in one {DT * 1e3:g} ms step')
            if max(b.peak_jerk) > max(skill_jerk, limits.jerk.max()) * 1.25:
                failures.append(f'{name}: acceleration jump, peak jerk {max(b.peak_jerk):.1f} rad/s^3 '
                                f'(skills {skill_jerk:.1f})')
            if label == 'blended' and b.duration > p.duration:
                failures.append(f'{name}: {b.duration:.3f} s longer than plain {p.duration:.3f} s')
        if 'retimed' in results:
            ratio = results['retimed'].metrics.duration / results['blended'].metrics.duration
            print(f'{plan:6s} retimed / taught timing {ratio:.3f}')
            if ratio > RETIME_RATIO:
                failures.append(f'{plan}: retimed {ratio:.3f} x the taught timing (> {RETIME_RATIO})')
    assert not failures, '; '.join(failures)
