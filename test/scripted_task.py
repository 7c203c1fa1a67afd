"""A scripted run of the reference task: pick the peg at B, insert it into A, extract it.

The script is plain joint trajectories sampled at the control rate (quintic joint moves between
task configurations, DH inverse kinematics along the Cartesian skill paths) plus gripper commands.
A test helper (on the tests' path): the sim and driver integration tests use it as a
known-good motion; it learns nothing, and nothing in the product runs it.
"""
import dataclasses

import numpy as np

from skillblend_driver import minimum_jerk, ur5e
from skillblend_sim import cell


@dataclasses.dataclass
class Segment:
    """One piece of the script.

    Attributes
    ----------
    name : str
    q : ndarray, shape (n, 6)
        Joint positions at the control period [rad] (the first sample is one period after start).
    gripper : float or None
        Gripper command sent before the segment (0 closed ... 1 open), None for no change.
    """

    name: str
    q: np.ndarray
    gripper: float = None


def quintic_move(q_start, q_goal, duration, period=ur5e.CONTROL_PERIOD):
    """Rest-to-rest minimum-jerk joint move, shape (n, 6) [rad], the first sample one period after start."""
    n = max(1, int(round(duration / period)))
    s = minimum_jerk.profile(np.arange(1, n + 1) / n)[0]
    q_start, q_goal = np.asarray(q_start, dtype=float), np.asarray(q_goal, dtype=float)
    return q_start + s[:, None] * (q_goal - q_start)


def resample(q, duration, period=ur5e.CONTROL_PERIOD):
    """Linear resampling of waypoints ``q`` (shape (m, 6)) to ``duration`` [s] at ``period``."""
    q = np.asarray(q, dtype=float)
    n = max(1, int(round(duration / period)))
    x = np.linspace(0.0, len(q) - 1.0, n + 1)[1:]
    return np.column_stack([np.interp(x, np.arange(len(q)), q[:, j]) for j in range(q.shape[1])])


def reference_task(geometry=None, period=ur5e.CONTROL_PERIOD):
    """The scripted pick at B, insertion into A and extraction, from HOME.

    Returns
    -------
    list of Segment
        ``to_above_b``, ``up_b`` (descend onto B), ``grasp`` (close, wait), ``down_b`` (lift),
        ``transfer`` (to the approach pose at A), ``insert_a``, ``extract_a``.
    """
    g = geometry or cell.CellGeometry()
    task = cell.task_configurations(g)
    paths = cell.skill_paths(g, n=100)
    up = cell.joint_path(*paths['up_b'], task['above_b'])
    down = cell.joint_path(*paths['down_b'], up[-1])
    insert = cell.joint_path(*paths['insert_a'], task['approach_a'])
    extract = cell.joint_path(*paths['extract_a'], insert[-1])
    return [
        Segment('to_above_b', quintic_move(task['home'], task['above_b'], 2.0, period), gripper=1.0),
        Segment('up_b', resample(up, 3.0, period)),
        Segment('grasp', np.repeat(up[-1:], int(round(1.0 / period)), axis=0), gripper=0.0),
        Segment('down_b', resample(down, 2.0, period)),
        Segment('transfer', quintic_move(down[-1], task['approach_a'], 3.0, period)),
        Segment('insert_a', resample(insert, 2.0, period)),
        Segment('extract_a', resample(extract, 2.0, period)),
    ]


def run(backend, segments, on_step=None):
    """Stream segments to a backend with ``servo_j`` + ``wait_period``.

    Parameters
    ----------
    backend : skillblend_driver.robot_interface.RobotBackend
    segments : list of Segment
    on_step : callable, optional
        Called as ``on_step(segment_name, k, q_command)`` after each period.
    """
    for segment in segments:
        if segment.gripper is not None:
            backend.set_gripper(segment.gripper)
        for k, q in enumerate(segment.q):
            backend.servo_j(q)
            backend.wait_period()
            if on_step is not None:
                on_step(segment.name, k, q)
