"""The `skillblend` command as a user runs it: the installed console script, real processes."""
import os
import pathlib
import subprocess

ROOT = pathlib.Path(__file__).resolve().parent.parent
SKILLBLEND = ROOT / 'install' / 'skillblend_bringup' / 'lib' / 'skillblend_bringup' / 'skillblend'


def run(*args, timeout=60):
    env = dict(os.environ)
    env.pop('_ROS_WHEELS_BOOTSTRAP_COMPLETE', None)
    return subprocess.run([str(SKILLBLEND), *args], capture_output=True, text=True, timeout=timeout, env=env)


def test_help_lists_every_subcommand():
    result = run('--help')
    assert result.returncode == 0
    for command in ('up', 'teach', 'import', 'learn', 'skills', 'sequence', 'execute', 'report', 'demo'):
        assert command in result.stdout


def test_a_missing_node_is_a_clear_error_not_a_traceback():
    result = run('--wait', '1', 'skills')
    assert result.returncode == 1
    assert 'lfd node is not running' in result.stderr and 'skillblend up' in result.stderr
    assert 'Traceback' not in result.stderr
    result = run('--wait', '1', 'sequence', 'up_b:gmr', 'down_b')
    assert result.returncode == 1 and 'blend node is not running' in result.stderr


def test_bad_arguments_are_refused_before_any_ros_call(tmp_path):
    result = run('sequence', 'up_b:spline')
    assert result.returncode == 1 and "method must be one of" in result.stderr
    bad = tmp_path / 'task.yaml'
    bad.write_text('steps: []\n')
    result = run('sequence', '--task', str(bad))
    assert result.returncode == 1 and 'non-empty' in result.stderr
    result = run('report', '--out', str(tmp_path))
    assert result.returncode == 1 and 'results.json' in result.stderr
