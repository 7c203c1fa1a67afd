"""The rolling bag writer core: valid after every roll (what a kill leaves), names, no overwrite."""
import os

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from skillblend_admittance.bag_recorder import RollingBagWriter, demo_bag_path, validate_name

STORE = get_typestore(Stores.ROS2_JAZZY)
JS = STORE.types['sensor_msgs/msg/JointState']
HEADER = STORE.types['std_msgs/msg/Header']
TIME = STORE.types['builtin_interfaces/msg/Time']


def joint_state(i):
    msg = JS(header=HEADER(stamp=TIME(sec=i // 500, nanosec=(i % 500) * 2_000_000), frame_id=''),
             name=['a'], position=np.array([float(i)]), velocity=np.array([0.0]), effort=np.array([], dtype=float))
    return STORE.serialize_cdr(msg, JS.__msgtype__)


def read_positions(path):
    with Reader(path) as reader:
        return [STORE.deserialize_cdr(raw, c.msgtype).position[0] for c, _, raw in reader.messages()]


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_bag_is_valid_after_every_roll(tmp_path, storage):
    path = tmp_path / 'demo'
    writer = RollingBagWriter(path, custom_data={'skill': 's', 'demo_id': '1'}, storage=storage)
    assert read_positions(path) == []                     # valid (empty) from the start
    for i in range(100):
        writer.add('/joint_states', 1_000 + i * 2_000_000, joint_state(i))
    assert writer.roll() == 100
    for i in range(100, 150):
        writer.add('/joint_states', 1_000 + i * 2_000_000, joint_state(i))
    # "Killed" here: the folder as it stands holds the finished part.
    assert read_positions(path) == list(range(100))
    writer.close()
    assert read_positions(path) == list(range(150))
    meta = yaml.safe_load(open(path / 'metadata.yaml'))['rosbag2_bagfile_information']
    assert meta['relative_file_paths'] == [f'demo_0.{"mcap" if storage == "mcap" else "db3"}',
                                           f'demo_1.{"mcap" if storage == "mcap" else "db3"}']
    assert meta['message_count'] == 150 and meta['custom_data'] == {'skill': 's', 'demo_id': '1'}
    assert sum(f['message_count'] for f in meta['files']) == 150
    assert meta['duration']['nanoseconds'] == 149 * 2_000_000
    assert writer.duration == pytest.approx(0.298)
    assert not (path / '.partial').exists()
    writer.add('/joint_states', 0, joint_state(0))       # after close: ignored
    assert read_positions(path) == list(range(150))


def test_writer_refuses_existing_folder_unknown_topic_and_storage(tmp_path):
    (tmp_path / 'x').mkdir()
    with pytest.raises(FileExistsError):
        RollingBagWriter(tmp_path / 'x')
    with pytest.raises(ValueError, match='storage'):
        RollingBagWriter(tmp_path / 'y', storage='bag')
    writer = RollingBagWriter(tmp_path / 'z')
    with pytest.raises(ValueError, match='not recorded'):
        writer.add('/other', 0, b'')


def test_names_and_paths(tmp_path):
    for good in ('Up_B', 'demo-3', 'v1.2'):
        assert validate_name('skill', good) == good
    for bad in ('', '.', '..', 'a/b', '../x', '.hidden', 'a..b', 'sp ace', 'x' * 65, 'é'):
        with pytest.raises(ValueError, match='not allowed'):
            validate_name('skill', bad)
    assert demo_bag_path(tmp_path, 'up_b', '') == (tmp_path / 'up_b' / '0').resolve()
    (tmp_path / 'up_b' / '0').mkdir(parents=True)
    (tmp_path / 'up_b' / '2').mkdir()
    assert demo_bag_path(tmp_path, 'up_b', '').name == '1'
    with pytest.raises(ValueError, match='refusing to overwrite'):
        demo_bag_path(tmp_path, 'up_b', '2')
    outside = tmp_path.parent / f'{tmp_path.name}_outside'
    outside.mkdir()
    os.symlink(outside, tmp_path / 'link')
    with pytest.raises(ValueError, match='outside the data directory'):
        demo_bag_path(tmp_path, 'link', '0')
