"""The cell fits the real UR5e demos: Up_B ends where the sim's gripper grasps the peg in B."""
import numpy as np
from scipy.spatial.transform import Rotation

from skillblend_driver import ur5e
from skillblend_sim import cell


def _load(folder, skill, name):
    demos = sorted(p for p in (folder / skill).iterdir() if p.is_dir())
    return [np.loadtxt(p / name, delimiter=',') for p in demos]


def test_up_b_demos_end_at_the_grasp_pose_of_the_cell(shared_demos):
    ends = np.array([tcp[-1] for tcp in _load(shared_demos, 'Up_B', 'record_tcp.txt')])
    # Every demo ends within 2 cm of the contract point (hand-guided spread), the mean within 5 mm.
    assert np.linalg.norm(ends[:, :3] - cell.FLANGE_AT_B, axis=1).max() < 0.02
    assert np.linalg.norm(ends[:, :3].mean(axis=0) - cell.FLANGE_AT_B) < 0.005
    # Pointing down, as the cell's grasp: the flange z-axis of every demo end within 5 deg of -z.
    z_axes = Rotation.from_rotvec(ends[:, 3:]).apply([0.0, 0.0, 1.0])
    assert np.degrees(np.arccos(-z_axes[:, 2])).max() < 5.0


def test_at_b_is_in_the_branch_of_the_demonstrated_joints(shared_demos):
    ends = np.array([q[-1] for q in _load(shared_demos, 'Up_B', 'record_j.txt')])
    # Same IK branch as the real arm at B (the wrist-3 angle only turns the gripper about a
    # cylinder's axis, so it may differ more).
    assert np.abs(ends.mean(axis=0)[:5] - cell.TASK['at_b'][:5]).max() < 0.1
    assert abs(ends.mean(axis=0)[5] - cell.TASK['at_b'][5]) < 0.2
    np.testing.assert_allclose(ur5e.forward_kinematics(cell.TASK['at_b'])[:3, 3], cell.FLANGE_AT_B, atol=1e-6)


def test_down_b_demos_lift_to_the_height_of_above_b(shared_demos):
    lifts = np.array([tcp[-1, 2] - tcp[0, 2] for tcp in _load(shared_demos, 'Down_B', 'record_tcp.txt')])
    starts = np.array([tcp[0, :3] for tcp in _load(shared_demos, 'Down_B', 'record_tcp.txt')])
    assert np.linalg.norm(starts.mean(axis=0) - cell.FLANGE_AT_B) < 0.01
    assert abs(lifts.mean() - (cell.LIFT_Z - cell.FLANGE_AT_B[2])) < 0.05
