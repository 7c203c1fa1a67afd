"""NodeGroup: nodes found through the ament index, one log each, a dead node reported with its log."""
import os
import stat

import pytest

from skillblend_bringup.processes import NodeGroup, find_executable, parameter_arguments, wait_until


def fake_prefix(root, package, executables):
    """An install prefix with ``package`` in the ament index and shell-script executables."""
    (root / 'share' / 'ament_index' / 'resource_index' / 'packages').mkdir(parents=True)
    (root / 'share' / 'ament_index' / 'resource_index' / 'packages' / package).touch()
    (root / 'lib' / package).mkdir(parents=True)
    for name, body in executables.items():
        path = root / 'lib' / package / name
        path.write_text('#!/bin/sh\n' + body + '\n')
        path.chmod(path.stat().st_mode | stat.S_IXUSR)
    return root


@pytest.fixture
def prefix(tmp_path, monkeypatch):
    root = fake_prefix(tmp_path / 'install', 'fake_pkg', {
        'dies': 'echo "starting with $*"; echo "Traceback: InvalidHandle" >&2; exit 3',
        'lives': 'trap "exit 0" INT; while true; do sleep 0.05; done',
    })
    monkeypatch.setenv('AMENT_PREFIX_PATH', os.pathsep.join(['', str(tmp_path / 'nowhere'), str(root)]))
    return root


def test_find_executable_uses_the_ament_index(prefix):
    assert find_executable('fake_pkg', 'dies') == prefix / 'lib' / 'fake_pkg' / 'dies'
    with pytest.raises(FileNotFoundError, match="no executable 'missing' of package 'fake_pkg'"):
        find_executable('fake_pkg', 'missing')
    with pytest.raises(FileNotFoundError, match='make build'):
        find_executable('other_pkg', 'dies')


def test_a_dead_node_is_named_with_its_exit_code_and_log(prefix, tmp_path):
    with NodeGroup(tmp_path / 'logs') as group:
        group.start('alive', package='fake_pkg', executable='lives')
        group.start('operator', {'rate': 100.0, 'flag': True}, package='fake_pkg', executable='dies')
        assert wait_until(lambda: not group.nodes['operator'].alive(), 10.0)
        assert group.nodes['alive'].alive()
        with pytest.raises(RuntimeError) as err:
            group.check_alive()
        text = str(err.value)
        assert 'node operator exited with code 3' in text
        assert str(tmp_path / 'logs' / 'operator.log') in text
        # stdout and stderr both reach the log, parameters as ros2 run passes them
        assert 'starting with --ros-args -p rate:=100.0 -p flag:=true' in text
        assert 'Traceback: InvalidHandle' in text
        codes = group.stop_all()
    assert codes == {'operator': 3, 'alive': 0}


def test_parameter_arguments_render_like_the_ros2_cli():
    assert parameter_arguments({}) == []
    assert parameter_arguments({'a': [0.1, 2], 'b': '', 'c': False, 'd': 'sim'}) == [
        '--ros-args', '-p', 'a:=[0.1,2]', '-p', "b:=''", '-p', 'c:=false', '-p', 'd:=sim']


def test_log_directory_is_created(tmp_path):
    NodeGroup(tmp_path / 'a' / 'b')
    assert (tmp_path / 'a' / 'b').is_dir()
