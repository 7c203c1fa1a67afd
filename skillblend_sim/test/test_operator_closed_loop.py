"""The operator guides the MuJoCo arm through the F/T sensor and the admittance law, in-process
(SimBackend + FtFilter + admittance cores, 500 Hz): no ROS, same physics as the driver's sim."""
import numpy as np

from skillblend_admittance import admittance
from skillblend_admittance.admittance import AdmittanceParams
from skillblend_admittance.ft_filter import FtFilter
from skillblend_sim import cell
from skillblend_sim import operator as op
from skillblend_sim.sim_backend import SimBackend


def test_operator_moves_the_sim_arm_along_down_b_through_admittance():
    positions, quaternions = cell.skill_paths()['down_b']
    backend = SimBackend(real_time=False, ft_noise=0.2, seed=1)
    backend.connect()
    backend.reset(cell.TASK['at_b'])
    for _ in range(50):
        backend.hold()
        backend.wait_period()
    rng = np.random.default_rng(2)
    plan = op.GuidePlan(positions, quaternions, op.NOMINAL_DURATIONS['down_b'],
                        op.draw_variation(rng, positions[-1] - positions[0]))
    hand = op.Operator(plan, rng=rng)
    params = AdmittanceParams(use_spring=False)
    state, ft = admittance.reset(), FtFilter()
    s = backend.read_state()
    ft.zero(s.wrench, s.tcp_quaternion)
    dt, t, P, Q = backend.period, 0.0, [], []
    while not hand.done and t < plan.duration + 3.0:
        s = backend.read_state()
        P.append(s.tcp_position)
        Q.append(s.tcp_quaternion)
        backend.apply_external_wrench(hand.step(t, s.tcp_position, s.tcp_quaternion))
        state, twist = admittance.step(params, state, ft.apply(s.wrench, s.tcp_quaternion, dt), s.wrench,
                                       s.tcp_position, s.tcp_quaternion, dt)
        assert not state.fault, state.fault
        backend.speed_l(twist, 0.5)   # the driver's default speedL acceleration [m/s^2]
        backend.wait_period()
        t += dt
    backend.disconnect()
    assert hand.done
    max_d, _, max_a = op.path_errors(np.array(P), np.array(Q), positions, quaternions)
    assert max_d < 0.004 and max_a < 0.02
    assert np.linalg.norm(P[-1] - positions[-1]) < 0.003
    assert np.linalg.norm(P[-1] - P[0]) > 0.95 * np.linalg.norm(positions[-1] - positions[0])
