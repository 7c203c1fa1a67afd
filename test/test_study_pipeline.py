"""The main job, shortened: `skillblend demo --quick` as a user runs it, real processes end to end.

Teaches every skill of the reference task in sim (operator + admittance + recorder), learns them by
DMP and GMR, executes two experiments and the moved-object variant in sim, and writes the report.
The figures checked here come from the executed runs (joint states measured in simulation).
"""
import json
import os
import pathlib
import subprocess

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from skillblend_blend.metrics import compute_metrics
from skillblend_bringup.trajectory_io import load_trajectory
from skillblend_driver import ur5e

ROOT = pathlib.Path(__file__).resolve().parent.parent
SKILLBLEND = ROOT / 'install' / 'skillblend_bringup' / 'lib' / 'skillblend_bringup' / 'skillblend'


def test_quick_demo_runs_the_pipeline_and_reports_executed_runs(tmp_path):
    out = tmp_path / 'report'
    env = dict(os.environ)
    env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)
    result = subprocess.run([str(SKILLBLEND), 'demo', '--quick', '--out', str(out)], capture_output=True, text=True,
                            timeout=900, env=env)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]
    results = json.loads((out / 'results.json').read_text())
    entries = {e['name']: e for e in results['experiments']}
    assert set(entries) == {'no_blend', 'full'}

    full, plain = entries['full'], entries['no_blend']
    assert full['success'] and full['task_success'], full['message']
    # the full method, as executed: the report's figures are those of the executed joint states,
    # recomputed here from the trajectory file
    t, q, _ = load_trajectory(out / full['executed_file'])
    m = compute_metrics(t, q).to_dict()
    # (the file's times went through the message's nanosecond durations)
    assert full['executed_metrics']['duration'] == pytest.approx(m['duration'], abs=1e-6)
    assert np.allclose(full['executed_metrics']['peak_acceleration'], m['peak_acceleration'], rtol=1e-3)
    assert full['max_tracking_error'] < 0.02
    np.testing.assert_allclose(q[0], ur5e.HOME, atol=0.01)
    np.testing.assert_allclose(q[-1], ur5e.HOME, atol=0.01)
    assert (out / full['plot']).stat().st_size > 10_000
    # executed within the limits, and smoother than the plain concatenation of the same skills
    assert np.all(np.array(m['peak_acceleration']) < ur5e.ACCELERATION_LIMITS)
    assert max(full['metrics']['peak_acceleration']) < 0.5 * max(full['unblended_metrics']['peak_acceleration'])
    # plain concatenation either executed, or the driver refused it for a limit its joins exceed
    # (measured jerk is not compared: third differences of measured positions are servo noise)
    if plain['success']:
        assert plain['task_success'] and plain['executed_file']
    else:
        assert 'limit exceeded' in plain['message'], plain['message']
        assert 'not executed' in (out / 'index.md').read_text()

    variant = results['variant']
    assert variant['success'] and variant['task_success'], variant.get('message')

    page = (out / 'index.md').read_text()
    assert '| no_blend' in page and '| full' in page and 'object A moved' in page

    # taught demonstrations are real rosbag2 bags with the recorded topics
    bags = sorted((out / 'data' / 'demos').glob('*/*/metadata.yaml'))
    skills = {b.parent.parent.name for b in bags}
    assert skills == {'up_b', 'down_b', 'insert_a', 'extract_a'} and len(bags) == 12
    with AnyReader([bags[0].parent]) as reader:
        topics = {c.topic for c in reader.connections}
        assert {'/joint_states', '/tcp_pose', '/wrench', '/wrench_filtered', '/cmd_twist'} <= topics
        assert sum(c.msgcount for c in reader.connections if c.topic == '/joint_states') > 500
    # the skill library holds both methods of every skill
    for skill in skills:
        meta = (out / 'data' / 'skills' / skill / 'skill.yaml').read_text()
        assert 'dmp' in meta and 'gmr' in meta
