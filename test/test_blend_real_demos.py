"""Real object-B demos: home -> Up_B -> Down_B -> Up_B -> Down_B -> home through the lfd and blend nodes.

For DMP-only, GMR-only and mixed: blended vs plain concatenation (rest-to-rest trapezoidal moves
under the same limits), printed side by side. Targets of issue 4: peak |qdd| at least 70 % lower,
duration no longer, no velocity jump (at most one sample of the acceleration limit), every
sample inside the UR5e limits. Numbers are recomputed here from the driver's interpolation of the
returned points (every 10 ms), sampled every 2 ms as it streams them.

Everything runs at the node's default scales (BlendOptions 0). The transfers are time-optimal,
so the blended peak is the acceleration limit in use (0.3 x 800 deg/s^2 = 4.2 rad/s^2); plain
DMP concatenation peaks at about 18 rad/s^2 (a 0.04 rad/s step where a DMP ends), GMR at about
140 rad/s^2 (GMR skills start and end moving). The peak target is checked against the plain
peak measured here, not against the limit.
"""
import subprocess

import numpy as np
import pytest
from ros_testing import ROOT, call_service, streamed_trajectory

from skillblend_driver import ur5e
from skillblend_msgs.msg import BlendOptions

#: every joining method on (all flags false means plain concatenation)
FULL_OPTIONS = BlendOptions(parabolic_blend=True, gmr_tolerance=True, qp_transition=True, time_parameterize=True)

pytestmark = pytest.mark.integration
DT = 0.002
PLANS = {
    'dmp': ['dmp', 'dmp', 'dmp', 'dmp'],
    'gmr': ['gmr', 'gmr', 'gmr', 'gmr'],
    'mixed': ['dmp', 'gmr', 'gmr', 'dmp'],
}


def test_object_b_sequence(shared_demos, tmp_path, launch_node, ros_node):
    from skillblend_msgs.msg import SkillStep
    from skillblend_msgs.srv import LearnSkill, SequenceSkills
    data = tmp_path / 'data'
    exe = ROOT / 'install' / 'skillblend_lfd' / 'lib' / 'skillblend_lfd' / 'skillblend-import'
    for skill in ('Up_B', 'Down_B'):
        out = subprocess.run([str(exe), str(shared_demos / skill), str(data)], capture_output=True, text=True)
        assert out.returncode == 0, out.stderr
    launch_node('skillblend_lfd', 'lfd', {'skill_dir': str(tmp_path / 'skills'), 'data_dir': str(data)})
    launch_node('skillblend_blend', 'blend')
    learn = ros_node.create_client(LearnSkill, '/lfd/learn_skill')
    seq = ros_node.create_client(SequenceSkills, '/blend/sequence_skills')
    for skill in ('Up_B', 'Down_B'):
        for method in ('dmp', 'gmr'):
            r = call_service(ros_node, learn, LearnSkill.Request(skill=skill, method=method, demos=[skill],
                                                                 trim_idle=True), 180)
            assert r.success, r.message
    amax = ur5e.ACCELERATION_LIMITS * 0.3  # the documented default acceleration_scale
    failures = []
    print(f'\n{"plan":6s} {"":8s} {"duration":>9s} {"peak|qdd|":>10s} {"rms qdd":>8s} {"max dv":>8s}')
    for plan, methods in PLANS.items():
        steps = [SkillStep(skill=s, method=m) for s, m in zip(['Up_B', 'Down_B', 'Up_B', 'Down_B'], methods)]
        req = SequenceSkills.Request(steps=steps, start_configuration=ur5e.HOME.tolist(),
                                     end_configuration=ur5e.HOME.tolist(), options=FULL_OPTIONS)
        res = call_service(ros_node, seq, req, 120)
        assert res.success, res.message
        # what the driver streams: its interpolation of the returned (10 ms) points, every 2 ms
        t, q = streamed_trajectory(res.trajectory, DT)
        v = np.diff(q, axis=0) / np.diff(t)[:, None]
        a = np.diff(v, axis=0) / DT
        jump = np.linalg.norm(np.diff(v, axis=0), axis=1).max()
        b, p = res.metrics, res.unblended_metrics
        for name, m in (('blended', b), ('plain', p)):
            print(f'{plan:6s} {name:8s} {m.duration:9.3f} {max(m.peak_acceleration):10.3f} '
                  f'{m.rms_acceleration:8.3f} {m.max_velocity_jump:8.4f}')
        print(f'{plan:6s} ratio peak |qdd| {max(b.peak_acceleration) / max(p.peak_acceleration):.3f}; '
              f'{res.message[:400]}')
        assert np.all(ur5e.within_position_limits(q))
        assert np.all(np.abs(v) <= ur5e.VELOCITY_LIMITS)
        assert np.all(np.abs(a) <= ur5e.ACCELERATION_LIMITS)
        assert jump <= np.linalg.norm(amax) * DT * 1.15, f'{plan}: velocity jump {jump}'  # 1.15: interpolation
        if b.duration > p.duration:
            failures.append(f'{plan}: blended {b.duration:.3f} s longer than plain {p.duration:.3f} s')
        # every version: the blended peak is at most the acceleration limit in use
        assert max(b.peak_acceleration) <= amax.max() * 1.001
        if max(b.peak_acceleration) > 0.3 * max(p.peak_acceleration):
            failures.append(f'{plan}: peak |qdd| {max(b.peak_acceleration):.2f} not 70 % below '
                            f'{max(p.peak_acceleration):.2f}')
    assert not failures, '; '.join(failures)
