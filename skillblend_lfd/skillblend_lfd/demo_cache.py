"""A validated array cache of a demo bag, kept inside the bag folder (``skillblend_cache.npz``).

Reading a bag with rosbags costs tens of ms per thousand messages (its MCAP reader walks every
record, metadata.yaml is parsed with ruamel); the arrays of a demo load from an npz in about a
millisecond. The cache holds the SHA-256 of every other file of the bag folder (names and
bytes) and is used only when that hash matches, so an edited, replaced or truncated bag is read
again. It is a plain npz (``allow_pickle=False``: arrays of numbers and strings only), written
atomically; a bag folder that cannot be written (read-only data) is simply not cached. The
cached demo is checked like a freshly read one.
"""
import hashlib
import io
import pathlib

import numpy as np

from skillblend_lfd.bag_io import TCP_POSE, WRENCH, BagError, Demo, check_demo, read_demo_bag
from skillblend_lfd.skill_library import atomic_write

CACHE_NAME = 'skillblend_cache.npz'
FORMAT = 1
_OPTIONAL = ('tcp_t', 'tcp_position', 'tcp_quaternion', 'wrench_t', 'wrench')


def content_hash(path):
    """SHA-256 (hex) over the names and bytes of every file in the bag folder but the cache."""
    h = hashlib.sha256()
    for f in sorted(pathlib.Path(path).iterdir()):
        if f.name == CACHE_NAME or not f.is_file():
            continue
        h.update(f.name.encode() + b'\0')
        with open(f, 'rb') as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b''):
                h.update(chunk)
        h.update(b'\0')
    return h.hexdigest()


def _to_arrays(demo, key):
    a = {'format': np.array([FORMAT]), 'sha256': np.array([key]), 't': demo.t, 'q': demo.q,
         'joint_names': np.array(demo.joint_names, dtype=str),
         'custom_keys': np.array(list(demo.custom), dtype=str),
         'custom_values': np.array([str(v) for v in demo.custom.values()], dtype=str)}
    for name in _OPTIONAL:
        value = getattr(demo, name)
        if value is not None:
            a[name] = value
    return a


def _from_arrays(a, path):
    custom = dict(zip(a['custom_keys'].tolist(), a['custom_values'].tolist()))
    demo = Demo(a['t'].astype(float), a['q'].astype(float), tuple(a['joint_names'].tolist()),
                skill=custom.get('skill', ''), demo_id=custom.get('demo_id', ''), path=str(path), custom=custom)
    for name in _OPTIONAL:
        if name in a:
            setattr(demo, name, a[name].astype(float))
    return demo


def load(path, key):
    """The cached Demo of bag ``path`` if its cache exists and matches ``key``, else None."""
    cache = pathlib.Path(path) / CACHE_NAME
    if not cache.is_file():
        return None
    try:
        with np.load(cache, allow_pickle=False) as z:
            a = {k: z[k] for k in z.files}
        if a['format'].tolist() != [FORMAT] or a['sha256'].tolist() != [key]:
            return None
        demo = _from_arrays(a, path)
        check_demo(demo)
    except (OSError, ValueError, KeyError, BagError):
        return None
    return demo


def store(path, key, demo):
    """Write the cache of bag ``path``; False (and nothing written) where the folder is not writable."""
    buf = io.BytesIO()
    np.savez(buf, **_to_arrays(demo, key))
    try:
        atomic_write(pathlib.Path(path) / CACHE_NAME, buf.getvalue())
    except OSError:
        return False
    return True


def read_demo(path):
    """The demo of bag ``path`` (every demo topic), from its cache when valid, else read and cached.

    Raises
    ------
    BagError
        As :func:`skillblend_lfd.bag_io.read_demo_bag`.
    """
    if not (pathlib.Path(path) / 'metadata.yaml').is_file():
        return read_demo_bag(path)             # raises the reader's error for a non-bag
    key = content_hash(path)
    demo = load(path, key)
    if demo is None:
        demo = read_demo_bag(path, topics=(TCP_POSE, WRENCH))
        store(path, key, demo)
    return demo
