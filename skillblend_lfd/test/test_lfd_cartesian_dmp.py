"""Cartesian DMP: rotation-vector conversion across pi, unit quaternions, goal orientation reached."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from skillblend_lfd.cartesian_dmp import (
    continuous_quaternions,
    fit_cartesian_dmp,
    fit_quaternion_dmp,
    rotvec_to_quaternions,
)


def angle_between(q1, q2):
    return (Rotation.from_quat(q1) * Rotation.from_quat(q2).inv()).magnitude()


def orientation_demo(n=1001, duration=2.0):
    """Rotation about a fixed axis from 2.9 to 3.4 rad (crosses pi), plus a wobble about another axis."""
    t = np.linspace(0, duration, n)
    s = t / duration
    s5 = s ** 3 * (10 - 15 * s + 6 * s * s)
    axis = np.array([1.0, 1.0, 0.2]) / np.linalg.norm([1.0, 1.0, 0.2])
    R = Rotation.from_rotvec(np.outer(2.9 + 0.5 * s5, axis)) * Rotation.from_rotvec(
        np.outer(0.2 * np.sin(np.pi * s), [0, 0, 1.0]))
    return t, R


def test_rotation_vectors_flipping_near_pi_become_continuous_quaternions():
    _, R = orientation_demo()
    rv = R.as_rotvec()            # wraps at pi: the vector jumps to the opposite direction
    assert np.max(np.linalg.norm(np.diff(rv, axis=0), axis=1)) > 5.0
    q = rotvec_to_quaternions(rv)
    assert np.all(np.einsum('ij,ij->i', q[1:], q[:-1]) > 0.99)
    assert np.allclose(angle_between(q, R.as_quat()), 0.0, atol=1e-9)


def test_continuity_flips_every_other_sign_flip():
    q = np.array([[0, 0, 0, 1.0], [0, 0, 0, -1.0], [0, 0, 0.1, -0.995], [0, 0, 0.1, 0.995]])
    out = continuous_quaternions(q)
    assert np.allclose(out[:, 3], [1, 1, 0.995, 0.995])


def test_quaternion_dmp_reproduces_demo_keeps_unit_norm_and_reaches_goal():
    t, R = orientation_demo()
    q = rotvec_to_quaternions(R.as_rotvec())
    d = fit_quaternion_dmp(t, q, n_basis=20)
    tt, qq, omega, _ = d.rollout()
    assert np.allclose(np.linalg.norm(qq, axis=1), 1.0, atol=1e-12)
    assert np.sqrt(np.mean(angle_between(qq, q) ** 2)) < 0.01   # [rad], the demo turns 0.5 rad
    assert angle_between(qq[-1], q[-1]) < 0.01
    assert np.linalg.norm(omega[0]) == 0.0


def test_quaternion_dmp_reaches_a_moved_goal_orientation():
    t, R = orientation_demo()
    d = fit_quaternion_dmp(t, rotvec_to_quaternions(R.as_rotvec()))
    goal = (Rotation.from_rotvec([0.0, 0.25, 0.0]) * R[-1]).as_quat()
    start = (Rotation.from_rotvec([0.1, 0.0, 0.0]) * R[0]).as_quat()
    _, qq, _, _ = d.rollout(start=start, goal=goal, duration=3.0, dt=0.005)
    assert np.allclose(np.linalg.norm(qq, axis=1), 1.0, atol=1e-12)
    assert angle_between(qq[0], start) < 1e-12
    assert angle_between(qq[-1], goal) < 0.01


def test_cartesian_dmp_position_and_orientation():
    t, R = orientation_demo()
    p = np.column_stack([0.3 + 0.1 * t, -0.2 + 0.05 * np.sin(t), 0.5 - 0.1 * t])
    d = fit_cartesian_dmp(t, p, rotvec_to_quaternions(R.as_rotvec()))
    goal_p = p[-1] + np.array([0.03, -0.02, 0.04])   # a few cm
    tt, pp, qq = d.rollout(goal=(goal_p, None))
    assert np.allclose(pp[-1], goal_p, atol=1e-3)
    assert np.abs(pp - p).max() < 0.1
    assert angle_between(qq[-1], R[-1].as_quat()) < 0.01


def test_orientation_integration_is_stable_at_coarse_samples():
    """dt / tau = 0.05 (above the explicit scheme's ~0.034 stability bound): sub-stepped, same motion."""
    t, R = orientation_demo(duration=1.0)
    d = fit_quaternion_dmp(t, rotvec_to_quaternions(R.as_rotvec()))
    goal = (Rotation.from_rotvec([0.0, 0.3, 0.0]) * R[-1]).as_quat()
    tf, qf, _, _ = d.rollout(goal=goal, dt=0.001)
    tc, qc, _, _ = d.rollout(goal=goal, dt=0.05)
    assert np.allclose(np.diff(tc), 0.05) and tc[-1] == pytest.approx(1.0)
    fine = qf[np.round(tc / 0.001).astype(int)]
    assert angle_between(qc, fine).max() < 1e-3
    assert angle_between(qc[-1], goal) < 0.01
