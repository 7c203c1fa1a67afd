"""Demo bags (rosbag2, MCAP or sqlite3) <-> arrays with ``rosbags``; no rclpy.

Topics (docs/DEVELOPING.md): ``/joint_states`` (sensor_msgs/msg/JointState, positions reordered to
the UR joint order by name), ``/tcp_pose`` (geometry_msgs/msg/PoseStamped, quaternion x y z w),
``/wrench`` (geometry_msgs/msg/WrenchStamped). Bag metadata ``custom_data`` holds ``skill`` and
``demo_id``. Sample times are the message header stamps, relative to the first joint state.
"""
import pathlib
from dataclasses import dataclass, field

import numpy as np
import yaml
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from skillblend_driver.ur5e import JOINT_NAMES

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
JOINT_STATES, TCP_POSE, WRENCH = '/joint_states', '/tcp_pose', '/wrench'
_TYPES = {JOINT_STATES: 'sensor_msgs/msg/JointState', TCP_POSE: 'geometry_msgs/msg/PoseStamped',
          WRENCH: 'geometry_msgs/msg/WrenchStamped'}


class BagError(ValueError):
    """A bag that cannot serve as a demo (missing, corrupt, empty, inconsistent)."""


@dataclass
class Demo:
    """One demonstration.

    Attributes
    ----------
    t : ndarray, shape (n,)
        [s] from the first joint state.
    q : ndarray, shape (n, dof)
        Joint positions [rad], UR order.
    tcp_t, tcp_position, tcp_quaternion : ndarray, shapes (m,), (m, 3), (m, 4), or None
        Flange pose samples [s], [m], (x, y, z, w).
    wrench_t, wrench : ndarray, shapes (k,), (k, 6), or None
    """

    t: np.ndarray
    q: np.ndarray
    joint_names: tuple
    tcp_t: np.ndarray = None
    tcp_position: np.ndarray = None
    tcp_quaternion: np.ndarray = None
    wrench_t: np.ndarray = None
    wrench: np.ndarray = None
    skill: str = ''
    demo_id: str = ''
    path: str = ''
    custom: dict = field(default_factory=dict)


def is_bag(path):
    """True if ``path`` is a rosbag2 folder (has metadata.yaml)."""
    return (pathlib.Path(path) / 'metadata.yaml').is_file()


def _stamp(header):
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def read_demo_bag(path):
    """Read a demo bag folder into a :class:`Demo`.

    Raises
    ------
    BagError
        Not a bag, unreadable/corrupt storage, no joint states, NaN/inf samples, or joint names
        that are not the UR joints.
    """
    path = pathlib.Path(path)
    if not is_bag(path):
        raise BagError(f'{path} is not a rosbag2 folder (no metadata.yaml)')
    rows = {JOINT_STATES: [], TCP_POSE: [], WRENCH: []}
    log_times = {JOINT_STATES: [], TCP_POSE: [], WRENCH: []}
    try:
        with Reader(path) as reader:
            conns = [c for c in reader.connections if c.topic in rows and c.msgtype == _TYPES[c.topic]]
            for conn, log_time, raw in reader.messages(connections=conns):
                msg = TYPESTORE.deserialize_cdr(raw, conn.msgtype)
                rows[conn.topic].append(msg)
                log_times[conn.topic].append(log_time * 1e-9)
    except BagError:
        raise
    except Exception as exc:   # rosbags raises several types for damaged storage
        raise BagError(f'cannot read bag {path}: {type(exc).__name__}: {exc}') from None
    custom = _custom_data(path)
    if not rows[JOINT_STATES]:
        raise BagError(f'bag {path} has no {JOINT_STATES} messages')
    names = tuple(rows[JOINT_STATES][0].name)
    if set(JOINT_NAMES) <= set(names):
        order = [names.index(n) for n in JOINT_NAMES]
        joint_names = JOINT_NAMES
    elif not names:
        order = list(range(len(rows[JOINT_STATES][0].position)))
        joint_names = tuple(f'joint_{i}' for i in order)
    else:
        order = list(range(len(names)))
        joint_names = names
    try:
        q = np.array([np.asarray(m.position, dtype=float)[order] for m in rows[JOINT_STATES]])
    except (IndexError, ValueError):
        raise BagError(f'bag {path}: joint states with inconsistent sizes') from None
    # Header stamps are the sample times; a publisher that leaves them unset (not increasing)
    # falls back to the bag's receive times.
    use_header = _increasing([_stamp(m.header) for m in rows[JOINT_STATES]])

    def times(topic):
        return np.array([_stamp(m.header) for m in rows[topic]] if use_header else log_times[topic])

    t = times(JOINT_STATES)
    t0 = t[0]
    demo = Demo(t - t0, q, joint_names, skill=custom.get('skill', ''), demo_id=custom.get('demo_id', ''),
                path=str(path), custom=custom)
    if rows[TCP_POSE]:
        ps = rows[TCP_POSE]
        demo.tcp_t = times(TCP_POSE) - t0
        demo.tcp_position = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for m in ps])
        demo.tcp_quaternion = np.array([[m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
                                         m.pose.orientation.w] for m in ps])
    if rows[WRENCH]:
        ws = rows[WRENCH]
        demo.wrench_t = times(WRENCH) - t0
        demo.wrench = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z,
                                 m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z] for m in ws])
    for name in ('t', 'q', 'tcp_position', 'tcp_quaternion', 'wrench'):
        value = getattr(demo, name)
        if value is not None and not np.all(np.isfinite(value)):
            raise BagError(f'bag {path}: {name} contains NaN or inf samples')
    if len(t) > 1 and np.any(np.diff(t) <= 0):
        raise BagError(f'bag {path}: joint state times (header stamps and receive times) do not increase')
    return demo


def _increasing(values):
    return len(values) < 2 or bool(np.all(np.diff(values) > 0))


def _custom_data(path):
    try:
        meta = yaml.safe_load((path / 'metadata.yaml').read_text())
        return dict(meta['rosbag2_bagfile_information'].get('custom_data') or {})
    except Exception:
        return {}


def write_demo_bag(path, t, q, tcp_position=None, tcp_quaternion=None, wrench=None, skill='', demo_id='',
                   storage='mcap', start_time=0.0, joint_names=JOINT_NAMES, stamp_headers=True):
    """Write a demo bag folder (must not exist) with the demo topics.

    Parameters
    ----------
    path : path-like
        New bag folder.
    t : ndarray, shape (n,)
        Sample times [s] (relative; ``start_time`` [s] is added to the stamps).
    q : ndarray, shape (n, dof)
        Joint positions [rad].
    tcp_position, tcp_quaternion : ndarray, shapes (n, 3), (n, 4), optional
    wrench : ndarray, shape (n, 6), optional
    storage : {'mcap', 'sqlite3'}
    stamp_headers : bool
        False leaves the header stamps at zero (only the bag's receive times carry the time).
    """
    path = pathlib.Path(path)
    if path.exists():
        raise FileExistsError(f'{path} exists; not overwriting')
    plugin = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}[storage]
    t = np.asarray(t, dtype=float)
    ns = np.round((t + start_time) * 1e9).astype(np.int64)
    T = TYPESTORE.types
    Time, Header = T['builtin_interfaces/msg/Time'], T['std_msgs/msg/Header']

    def header(k):
        stamp = int(ns[k]) if stamp_headers else 0
        return Header(stamp=Time(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000), frame_id='base')

    empty = np.zeros(0)
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        writer.set_custom_data('skill', str(skill))
        writer.set_custom_data('demo_id', str(demo_id))
        c_js = writer.add_connection(JOINT_STATES, _TYPES[JOINT_STATES], typestore=TYPESTORE)
        c_tcp = writer.add_connection(TCP_POSE, _TYPES[TCP_POSE], typestore=TYPESTORE) \
            if tcp_position is not None else None
        c_w = writer.add_connection(WRENCH, _TYPES[WRENCH], typestore=TYPESTORE) if wrench is not None else None
        Pose, Point, Quat = T['geometry_msgs/msg/Pose'], T['geometry_msgs/msg/Point'], T['geometry_msgs/msg/Quaternion']
        Wrench, Vec = T['geometry_msgs/msg/Wrench'], T['geometry_msgs/msg/Vector3']
        for k in range(len(t)):
            h = header(k)
            msg = T[_TYPES[JOINT_STATES]](header=h, name=list(joint_names), velocity=empty, effort=empty,
                                          position=np.ascontiguousarray(q[k], dtype=float))
            writer.write(c_js, int(ns[k]), TYPESTORE.serialize_cdr(msg, _TYPES[JOINT_STATES]))
            if c_tcp is not None:
                p, o = tcp_position[k], tcp_quaternion[k]
                pose = Pose(position=Point(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                            orientation=Quat(x=float(o[0]), y=float(o[1]), z=float(o[2]), w=float(o[3])))
                msg = T[_TYPES[TCP_POSE]](header=h, pose=pose)
                writer.write(c_tcp, int(ns[k]), TYPESTORE.serialize_cdr(msg, _TYPES[TCP_POSE]))
            if c_w is not None:
                w = [float(v) for v in wrench[k]]
                msg = T[_TYPES[WRENCH]](header=h, wrench=Wrench(force=Vec(x=w[0], y=w[1], z=w[2]),
                                                                 torque=Vec(x=w[3], y=w[4], z=w[5])))
                writer.write(c_w, int(ns[k]), TYPESTORE.serialize_cdr(msg, _TYPES[WRENCH]))
    return path
