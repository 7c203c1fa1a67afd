"""Demo bags: round trip (MCAP, sqlite3), joint order by name, multi-file bags, corrupt and empty bags,
bulk decoding of one-layout topics, reading only some topics."""
import shutil

import numpy as np
import pytest
import yaml

from skillblend_driver import ur5e
from skillblend_driver.ur5e import JOINT_NAMES
from skillblend_lfd.bag_io import (
    JOINT_STATES,
    TYPESTORE,
    BagError,
    _decode,
    _decode_bulk,
    read_demo_bag,
    write_demo_bag,
)


def arrays(n=200):
    t = np.arange(n) * 0.002
    q = np.column_stack([np.sin(t + i) for i in range(6)])
    pos = np.column_stack([t, 2 * t, 0.5 + 0 * t])
    quat = np.tile([0.0, 0.0, np.sin(0.2), np.cos(0.2)], (n, 1))
    wrench = np.column_stack([t * i for i in range(6)])
    return t, q, pos, quat, wrench


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_round_trip(tmp_path, storage):
    t, q, pos, quat, wrench = arrays()
    write_demo_bag(tmp_path / 'bag', t, q, pos, quat, wrench, skill='Up_B', demo_id='7', storage=storage,
                   start_time=1.7e9)
    d = read_demo_bag(tmp_path / 'bag')
    assert (d.skill, d.demo_id) == ('Up_B', '7')
    assert d.joint_names == JOINT_NAMES
    assert np.array_equal(d.q, q)
    assert np.allclose(d.t, t, atol=1e-6)
    assert np.allclose(d.tcp_position, pos) and np.allclose(d.tcp_quaternion, quat) and np.allclose(d.wrench, wrench)


def test_unstamped_headers_fall_back_to_receive_times(tmp_path):
    t, q, pos, quat, _ = arrays()
    write_demo_bag(tmp_path / 'bag', t, q, pos, quat, start_time=5.0, stamp_headers=False)
    d = read_demo_bag(tmp_path / 'bag')
    assert np.allclose(d.t, t, atol=1e-9) and np.allclose(d.tcp_t, t, atol=1e-9)


def test_refuses_to_overwrite(tmp_path):
    t, q, *_ = arrays()
    write_demo_bag(tmp_path / 'bag', t, q)
    with pytest.raises(FileExistsError):
        write_demo_bag(tmp_path / 'bag', t, q)


def test_joint_states_are_reordered_by_name(tmp_path):
    t, q, *_ = arrays()
    perm = [3, 0, 5, 1, 4, 2]
    write_demo_bag(tmp_path / 'bag', t, q[:, perm], joint_names=[JOINT_NAMES[i] for i in perm])
    assert np.array_equal(read_demo_bag(tmp_path / 'bag').q, q)


def test_multi_file_bag_is_read_in_full(tmp_path):
    """A bag split into two MCAP files listed in one metadata.yaml (as a splitting recorder writes)."""
    t, q, pos, quat, wrench = arrays(300)
    write_demo_bag(tmp_path / 'a', t[:150], q[:150], pos[:150], quat[:150], skill='s', demo_id='1')
    write_demo_bag(tmp_path / 'b', t[150:], q[150:], pos[150:], quat[150:], skill='s', demo_id='1')
    split = tmp_path / 'split'
    split.mkdir()
    shutil.copy(tmp_path / 'a' / 'a.mcap', split / 'split_0.mcap')
    shutil.copy(tmp_path / 'b' / 'b.mcap', split / 'split_1.mcap')
    ma = yaml.safe_load((tmp_path / 'a' / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    mb = yaml.safe_load((tmp_path / 'b' / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    meta = dict(ma)
    meta['relative_file_paths'] = ['split_0.mcap', 'split_1.mcap']
    meta['files'] = [dict(ma['files'][0], path='split_0.mcap'), dict(mb['files'][0], path='split_1.mcap')]
    meta['message_count'] = ma['message_count'] + mb['message_count']
    meta['duration'] = {'nanoseconds': int(t[-1] * 1e9) + 1}
    for topic_a, topic_b in zip(meta['topics_with_message_count'], mb['topics_with_message_count']):
        topic_a['message_count'] += topic_b['message_count']
    (split / 'metadata.yaml').write_text(yaml.safe_dump({'rosbag2_bagfile_information': meta}))
    d = read_demo_bag(split)
    assert np.array_equal(d.q, q) and np.allclose(d.tcp_position, pos)


def test_corrupt_empty_and_missing_bags_raise_clear_errors(tmp_path):
    t, q, *_ = arrays()
    write_demo_bag(tmp_path / 'bag', t, q)
    data = tmp_path / 'bag' / 'bag.mcap'
    data.write_bytes(data.read_bytes()[: len(data.read_bytes()) // 3])
    with pytest.raises(BagError, match='cannot read bag'):
        read_demo_bag(tmp_path / 'bag')
    write_demo_bag(tmp_path / 'empty', t[:0], q[:0])
    with pytest.raises(BagError, match='no /joint_states'):
        read_demo_bag(tmp_path / 'empty')
    with pytest.raises(BagError, match='not a rosbag2 folder'):
        read_demo_bag(tmp_path)
    (tmp_path / 'garbage').mkdir()
    (tmp_path / 'garbage' / 'metadata.yaml').write_text('not: [a bag')
    with pytest.raises(BagError):
        read_demo_bag(tmp_path / 'garbage')


def test_non_finite_samples_are_rejected(tmp_path):
    t, q, *_ = arrays()
    q = q.copy()
    q[20, 2] = np.nan
    write_demo_bag(tmp_path / 'bag', t, q)
    with pytest.raises(BagError, match='NaN or inf'):
        read_demo_bag(tmp_path / 'bag')


def _joint_state(k, names=ur5e.JOINT_NAMES):
    T = TYPESTORE.types
    header = T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec=k, nanosec=1000 * k), frame_id='base')
    msg = T['sensor_msgs/msg/JointState'](header=header, name=list(names), position=np.arange(6.0) + 0.1 * k,
                                         velocity=np.array([]), effort=np.array([]))
    return TYPESTORE.serialize_cdr(msg, 'sensor_msgs/msg/JointState')


def test_bulk_decoding_matches_the_deserialiser_and_refuses_other_layouts():
    raws = [_joint_state(k) for k in range(50)]
    stamps, values, _ = _decode_bulk(JOINT_STATES, 'sensor_msgs/msg/JointState', raws)
    expected = [TYPESTORE.deserialize_cdr(r, 'sensor_msgs/msg/JointState') for r in raws]
    assert np.array_equal(values, [m.position for m in expected])
    assert np.allclose(stamps, [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in expected])
    # One message with other (same-length) names: not one layout, so message by message, still right.
    other = list(ur5e.JOINT_NAMES)
    other[0], other[1] = other[1], other[0]
    raws[20] = _joint_state(20, other)
    assert _decode_bulk(JOINT_STATES, 'sensor_msgs/msg/JointState', raws) is None
    _, values, _ = _decode(JOINT_STATES, 'sensor_msgs/msg/JointState', raws)
    assert np.array_equal(values[20], np.arange(6.0) + 2.0)


def test_reading_only_the_joint_states_leaves_the_other_topics_out(tmp_path):
    t = np.arange(20) * 0.01
    q = ur5e.HOME + np.outer(t, np.ones(6))
    write_demo_bag(tmp_path / 'bag', t, q, tcp_position=np.zeros((20, 3)),
                   tcp_quaternion=np.tile([0, 0, 0, 1.0], (20, 1)), wrench=np.ones((20, 6)))
    d = read_demo_bag(tmp_path / 'bag', topics=(JOINT_STATES,))
    assert np.array_equal(d.q, q) and d.tcp_position is None and d.wrench is None
    full = read_demo_bag(tmp_path / 'bag')
    assert np.array_equal(full.wrench, np.ones((20, 6))) and np.array_equal(full.tcp_quaternion[:, 3], np.ones(20))
