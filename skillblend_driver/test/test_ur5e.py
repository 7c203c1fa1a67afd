"""UR5e model facts against independent data: the real demos' recorded flange poses."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from skillblend_driver import ur5e


def test_home_is_inside_limits():
    assert ur5e.within_position_limits(ur5e.HOME, margin=0.1)


def test_fk_of_zero_configuration_matches_dh_by_hand():
    # q = 0: x = a2 + a3, y = -(d4 + d6), z = d1 - d5 for the UR DH convention.
    T = ur5e.forward_kinematics(np.zeros(6))
    expected = [ur5e.DH_A[1] + ur5e.DH_A[2], -(ur5e.DH_D[3] + ur5e.DH_D[5]), ur5e.DH_D[0] - ur5e.DH_D[4]]
    np.testing.assert_allclose(T[:3, 3], expected, atol=1e-12)


def test_fk_matches_recorded_flange_pose(shared_demos):
    q = np.loadtxt(shared_demos / 'Up_B' / '1' / 'record_j.txt', delimiter=',')
    tcp = np.loadtxt(shared_demos / 'Up_B' / '1' / 'record_tcp.txt', delimiter=',')
    position, quaternion = ur5e.flange_pose(q)
    assert np.abs(position - tcp[:, :3]).max() < 2e-3  # the README: within 1.7 mm
    angle = (Rotation.from_quat(quaternion).inv() * Rotation.from_rotvec(tcp[:, 3:])).magnitude()
    assert angle.max() < 0.01


@pytest.mark.parametrize('bad', [np.full(6, 7.0), np.array([0, 0, 3.3, 0, 0, 0])])
def test_limits_reject_out_of_range(bad):
    assert not ur5e.within_position_limits(bad)


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(0)
    q = ur5e.HOME + rng.uniform(-0.5, 0.5, 6)
    J = ur5e.jacobian(q)
    eps = 1e-6
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = eps
        p1, q1 = ur5e.flange_pose(q + dq)
        p0, q0 = ur5e.flange_pose(q - dq)
        np.testing.assert_allclose((p1 - p0) / (2 * eps), J[:3, i], atol=1e-6)
        w = (Rotation.from_quat(q1) * Rotation.from_quat(q0).inv()).as_rotvec() / (2 * eps)
        np.testing.assert_allclose(w, J[3:, i], atol=1e-6)


def test_inverse_kinematics_recovers_a_configuration():
    rng = np.random.default_rng(1)
    q_true = ur5e.HOME + rng.uniform(-0.4, 0.4, 6)
    position, quaternion = ur5e.flange_pose(q_true)
    q = ur5e.inverse_kinematics(position, quaternion, q_true + 0.1)
    np.testing.assert_allclose(q, q_true, atol=1e-5)


def test_inverse_kinematics_rejects_unreachable_pose():
    with pytest.raises(ValueError, match='did not converge'):
        ur5e.inverse_kinematics([3.0, 0.0, 0.0], [0, 0, 0, 1], ur5e.HOME)
