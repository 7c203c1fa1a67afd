"""The admittance law against closed-form mass-damper(-spring) solutions and known rotations."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from skillblend_admittance import admittance
from skillblend_admittance.admittance import AdmittanceParams

DT = 0.002


def run(params, wrench, duration, dt=DT):
    state = admittance.reset()
    states = []
    for _ in range(int(round(duration / dt))):
        state, _ = admittance.update(params, state, wrench, dt)
        states.append(state)
    return states


def test_study_masses_from_rise_time():
    p = AdmittanceParams()
    assert p.mass_p == pytest.approx(10.0)        # K_p t_r^2 = 10 * 1.0^2
    assert p.mass_o == pytest.approx(0.1 * 0.81)  # K_o t_r^2 = 0.1 * 0.9^2


def test_force_step_matches_mass_damper_spring_closed_form():
    p = AdmittanceParams(use_spring=True)
    M, D, K = p.mass_p, p.damping_p, p.stiffness_p
    f = np.array([3.0, -2.0, 5.0, 0.0, 0.0, 0.0])
    states = run(p, f, 4.0)
    t = DT * np.arange(1, len(states) + 1)
    s1, s2 = np.roots([M, D, K])  # overdamped: two real poles
    assert np.isreal(s1) and np.isreal(s2)
    s1, s2 = float(np.real(s1)), float(np.real(s2))
    shape = 1.0 - (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s2 - s1)
    vshape = -(np.exp(s1 * t) - np.exp(s2 * t)) / (M * (s2 - s1))
    x = np.array([s.position for s in states])
    v = np.array([s.velocity for s in states])
    np.testing.assert_allclose(x, np.outer(shape, f[:3] / K), atol=1e-9)
    np.testing.assert_allclose(v, np.outer(vshape, f[:3]), atol=1e-9)
    # Steady state of the spring: f / K (slow pole ~ 2 s: run 30 s at 10 ms).
    np.testing.assert_allclose(run(p, f, 30.0, dt=0.01)[-1].position, f[:3] / K, rtol=1e-3)


def test_free_guiding_force_step_matches_mass_damper_closed_form():
    p = AdmittanceParams(use_spring=False)
    M, D = p.mass_p, p.damping_p
    f = np.array([0.0, 10.0, 0.0, 0.0, 0.0, 0.0])
    states = run(p, f, 3.0, dt=0.01)
    t = 0.01 * np.arange(1, len(states) + 1)
    v = np.array([s.velocity[1] for s in states])
    x = np.array([s.position[1] for s in states])
    np.testing.assert_allclose(v, 10.0 / D * (1 - np.exp(-D * t / M)), atol=1e-9)
    np.testing.assert_allclose(x, 10.0 / D * (t - M / D * (1 - np.exp(-D * t / M))), atol=1e-9)


def test_torque_step_free_rotation_angle_matches_closed_form():
    p = AdmittanceParams(use_spring=False)
    M, D = p.mass_o, p.damping_o
    mu = np.array([0.0, 0.03, 0.04])  # |mu| = 0.05 N m
    states = run(p, np.concatenate([np.zeros(3), mu]), 1.0)
    T = DT * len(states)
    tau = M / D
    angle = np.linalg.norm(mu) / D * (T - tau * (1 - np.exp(-T / tau)))
    rv = Rotation.from_quat(states[-1].quaternion).as_rotvec()
    np.testing.assert_allclose(rv, angle * mu / np.linalg.norm(mu), atol=1e-9)
    np.testing.assert_allclose(states[-1].angular_velocity, mu / D * (1 - np.exp(-T / tau)), atol=1e-9)


def test_torque_step_with_rotational_spring_settles_at_spring_balance():
    p = AdmittanceParams(use_spring=True)
    mu = 0.05
    states = run(p, [0, 0, 0, mu, 0, 0], 60.0, dt=0.01)  # slow pole ~ 5 s
    # 2 K_o sin(theta / 2) = mu at rest.
    expected = 2 * np.arcsin(mu / (2 * p.stiffness_o))
    angle = Rotation.from_quat(states[-1].quaternion).magnitude()
    assert angle == pytest.approx(expected, rel=1e-3)
    assert np.linalg.norm(states[-1].angular_velocity) < 1e-3


def test_quaternion_integration_unit_norm_and_known_rotation():
    omega = np.array([0.3, -0.5, 0.8])  # [rad/s]
    q = Rotation.from_euler('xyz', [0.2, -0.4, 1.0]).as_quat()
    q0 = q.copy()
    dt, n = 0.002, 5000
    norms = []
    for _ in range(n):
        q = admittance.quaternion_exp_step(q, omega, dt)
        norms.append(np.linalg.norm(q))
    np.testing.assert_allclose(norms, 1.0, atol=1e-12)
    T = dt * n
    expected = Rotation.from_rotvec(omega * T) * Rotation.from_quat(q0)
    assert (expected.inv() * Rotation.from_quat(q)).magnitude() < 1e-9
    # Rotation angle |omega| T about omega (mod 2 pi).
    rel = Rotation.from_quat(q) * Rotation.from_quat(q0).inv()
    angle = np.linalg.norm(omega) * T % (2 * np.pi)
    angle = min(angle, 2 * np.pi - angle)
    assert rel.magnitude() == pytest.approx(angle, abs=1e-9)


def test_force_limit_trips_and_stays_tripped():
    p = AdmittanceParams(use_spring=False)
    state = admittance.reset()
    state, twist = admittance.step(p, state, [5, 0, 0, 0, 0, 0], [5, 0, 0, 0, 0, 0], [0.3, 0, 0.4], DT)
    assert twist[0] > 0
    state, twist = admittance.step(p, state, [5, 0, 0, 0, 0, 0], [0, 160, 0, 0, 0, 0], [0.3, 0, 0.4], DT)
    assert 'exceeds the limit 150.0 N' in state.fault
    np.testing.assert_array_equal(twist, 0.0)
    state, twist = admittance.step(p, state, [5, 0, 0, 0, 0, 0], [5, 0, 0, 0, 0, 0], [0.3, 0, 0.4], DT)
    np.testing.assert_array_equal(twist, 0.0)
    assert admittance.reset().fault == ''


def test_velocity_caps_keep_direction_and_workspace_blocks_outward_motion():
    p = AdmittanceParams(max_linear_speed=0.1, max_angular_speed=0.2)
    capped = admittance.limit_twist(p, [0.3, 0.4, 0, 0, 0, 1.0], [0.3, 0, 0.4])
    np.testing.assert_allclose(capped, [0.06, 0.08, 0, 0, 0, 0.2])
    # Outside the box below z = 0 and beyond x max: only motions back inside pass.
    out = admittance.limit_twist(p, [0.05, 0.02, -0.05, 0, 0, 0], [0.95, 0, -0.01])
    np.testing.assert_allclose(out[:3], [0, 0.02, 0])
    back = admittance.limit_twist(p, [-0.05, 0, 0.05, 0, 0, 0], [0.95, 0, -0.01])
    np.testing.assert_allclose(back[:3], [-0.05, 0, 0.05])


def test_bad_parameters_rejected():
    with pytest.raises(ValueError, match='damping_p'):
        AdmittanceParams(damping_p=0.0)
    with pytest.raises(ValueError, match='workspace box'):
        AdmittanceParams(workspace_min=[0, 0, 0], workspace_max=[1, -1, 1])
    with pytest.raises(ValueError, match='dt must be positive'):
        admittance.update(AdmittanceParams(), admittance.reset(), np.zeros(6), 0.0)
