"""Trajectory files: ``.npz`` with ``t`` (n,) [s], ``q`` (n, 6) [rad] and optional ``qd`` (n, 6) [rad/s].

Written atomically, read back validated and never unpickled.
"""
import pathlib

import numpy as np

from skillblend_driver import ur5e


def save_trajectory(path, t, q, qd=None):
    """Write a trajectory as .npz (t (n,) [s], q (n, 6) [rad], optional qd (n, 6) [rad/s]), atomically."""
    path = pathlib.Path(path)
    tmp = path.with_name(path.name + '.tmp.npz')
    arrays = {'t': np.asarray(t, float), 'q': np.asarray(q, float)}
    if qd is not None:
        arrays['qd'] = np.asarray(qd, float)
    np.savez(tmp, **arrays)
    tmp.replace(path)


def load_trajectory(path):
    """Read a trajectory .npz written by :func:`save_trajectory`.

    Returns
    -------
    t : ndarray, shape (n,)
        [s]
    q : ndarray, shape (n, 6)
        [rad]
    qd : ndarray, shape (n, 6) or None
        [rad/s]

    Raises
    ------
    ValueError
        For missing arrays, wrong shapes or non-finite values.
    """
    with np.load(path, allow_pickle=False) as data:
        if 't' not in data or 'q' not in data:
            raise ValueError(f'{path}: a trajectory file needs arrays t and q')
        t, q = np.asarray(data['t'], float), np.asarray(data['q'], float)
        qd = np.asarray(data['qd'], float) if 'qd' in data else None
    if t.ndim != 1 or q.shape != (t.size, ur5e.DOF) or not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
        raise ValueError(f'{path}: t must be (n,) and q (n, {ur5e.DOF}), all finite')
    return t, q, qd
