"""Dead band + log law on known inputs, bias zeroing, tool gravity on a known payload, low-pass."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from skillblend_admittance.ft_filter import (
    GRAVITY,
    FtFilter,
    FtFilterParams,
    dead_band_log,
    sensor_was_zeroed,
    tool_gravity_wrench,
)


def test_dead_band_zeroes_small_inputs():
    x = np.array([-2.5, -1.0, 0.0, 0.7, 2.5])
    np.testing.assert_array_equal(dead_band_log(x, 2.5, 10.0, 10.0), 0.0)


def test_log_law_known_values_and_odd_symmetry():
    # excess 10 N over the band with k = s = 10 N: 10 ln 2.
    assert dead_band_log(12.5, 2.5, 10.0, 10.0) == pytest.approx(10.0 * np.log(2.0))
    assert dead_band_log(-12.5, 2.5, 10.0, 10.0) == pytest.approx(-10.0 * np.log(2.0))
    # e - 1 excess with s = 1 gives exactly k.
    assert dead_band_log(0.05 + (np.e - 1) * 0.5, 0.05, 0.5, 0.5) == pytest.approx(0.5)
    # slope k / s at the band edge, compressing above.
    eps = 1e-6
    assert (dead_band_log(2.5 + eps, 2.5, 10.0, 10.0) / eps) == pytest.approx(1.0, rel=1e-4)
    assert dead_band_log(30.0, 2.5, 10.0, 10.0) < 30.0 - 2.5


def test_filter_uses_force_and_torque_bands():
    f = FtFilter(FtFilterParams())
    out = f.apply([3.0, 2.0, -4.5, 0.04, 0.06, -0.1], [0, 0, 0, 1], 0.002)
    np.testing.assert_allclose(out, [10 * np.log1p(0.05), 0.0, -10 * np.log1p(0.2),
                                     0.0, 0.5 * np.log1p(0.02), -0.5 * np.log1p(0.1)])


def test_gravity_compensation_known_payload():
    m, cog = 1.2, np.array([0.0, 0.0, 0.1])  # 1.2 kg, 10 cm along the flange z axis
    # Flange z pointing down (tool hanging): the lever arm is vertical, no torque.
    down = Rotation.from_euler('x', np.pi).as_quat()
    np.testing.assert_allclose(tool_gravity_wrench(m, cog, down), [0, 0, -m * GRAVITY, 0, 0, 0], atol=1e-12)
    # Flange z along base +x (tool horizontal): torque = r x F = (0.1, 0, 0) x (0, 0, -mg) = (0, 0.1 mg, 0).
    side = Rotation.from_euler('y', np.pi / 2).as_quat()
    np.testing.assert_allclose(tool_gravity_wrench(m, cog, side),
                               [0, 0, -m * GRAVITY, 0, 0.1 * m * GRAVITY, 0], atol=1e-12)


def test_bias_zeroed_at_enable_then_pose_dependent_compensation():
    m, cog = 1.2, np.array([0.0, 0.0, 0.1])
    params = FtFilterParams(tool_mass=m, tool_cog=cog, dead_band_force=0.0, dead_band_torque=0.0)
    f = FtFilter(params)
    sensor_offset = np.array([1.0, -2.0, 0.5, 0.01, 0.02, -0.03])
    down = Rotation.from_euler('x', np.pi).as_quat()
    side = Rotation.from_euler('y', np.pi / 2).as_quat()
    raw_down = sensor_offset + tool_gravity_wrench(m, cog, down)
    f.zero(raw_down, down)
    np.testing.assert_allclose(f.compensate(raw_down, down), 0.0, atol=1e-12)
    # Rotate the tool: the raw reading changes by the weight's torque, the compensated one stays 0.
    raw_side = sensor_offset + tool_gravity_wrench(m, cog, side)
    np.testing.assert_allclose(f.compensate(raw_side, side), 0.0, atol=1e-12)
    push = np.array([0, 5.0, 0, 0, 0, 0])
    np.testing.assert_allclose(f.compensate(raw_side + push, side), push, atol=1e-12)


def test_lowpass_first_order_step():
    fc, dt = 5.0, 0.002
    params = FtFilterParams(lowpass_cutoff=fc, dead_band_force=0.0)
    f = FtFilter(params)
    f.apply(np.zeros(6), [0, 0, 0, 1], dt)
    outs = [f.apply([1.0, 0, 0, 0, 0, 0], [0, 0, 0, 1], dt)[0] for _ in range(200)]
    alpha = dt / (1 / (2 * np.pi * fc) + dt)
    expected_in = 1 - (1 - alpha) ** np.arange(1, 201)
    np.testing.assert_allclose(outs, 10 * np.log1p(expected_in / 10), rtol=1e-12)


def test_bad_filter_parameters_rejected():
    with pytest.raises(ValueError, match='dead_band_force'):
        FtFilterParams(dead_band_force=-1.0)
    with pytest.raises(ValueError, match='log_scale_torque'):
        FtFilterParams(log_scale_torque=0.0)


def test_zeroing_the_sensor_while_in_use_leaves_no_phantom_force():
    f = FtFilter()
    offset = np.array([6.0, -4.0, 12.0, 0.3, 0.0, -0.2])   # the resting reading at enable
    f.zero(offset, [0, 0, 0, 1])
    np.testing.assert_array_equal(f.apply(offset, [0, 0, 0, 1], 0.002), 0.0)
    # The driver zeroes the sensor: from the next sample on it reads 0 at rest. Without following
    # that, the filter would see -offset, a phantom push of 10 ln(1 + 9.5/10) N along -z.
    np.testing.assert_array_equal(f.apply(np.zeros(6), [0, 0, 0, 1], 0.002), 0.0)
    assert f.sensor_zeroings == 1
    push = np.array([10.0, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(f.apply(push, [0, 0, 0, 1], 0.002), [10 * np.log1p(0.75), 0, 0, 0, 0, 0])


def test_a_hand_passing_through_zero_is_not_a_sensor_zeroing():
    f = FtFilter()
    offset = np.array([6.0, 0, 0, 0, 0, 0])
    f.zero(offset, [0, 0, 0, 1])
    # A push from +20 N to -20 N along x in 0.5 s (0.16 N per 2 ms sample) crosses raw = 0.
    pushes = np.linspace(20.0, -20.0, 251)
    out = [f.apply(offset + [x, 0, 0, 0, 0, 0], [0, 0, 0, 1], 0.002)[0] for x in pushes]
    assert f.sensor_zeroings == 0
    np.testing.assert_allclose(out, dead_band_log(pushes, 2.5, 10.0, 10.0))


def test_a_stepping_hand_on_a_small_bias_is_left_alone():
    # The sim's operator may drop its push from 8 N to 0 in one sample; with a resting reading
    # inside the dead band a zeroing could leave no phantom anyway, so nothing is re-zeroed.
    f = FtFilter()
    rest = np.array([1.0, -2.0, 0.5, 0.01, 0.0, -0.02])
    f.zero(rest, [0, 0, 0, 1])
    f.apply(rest + [8.0, 0, 0, 0, 0, 0], [0, 0, 0, 1], 0.002)
    f.apply(np.zeros(6) + [0.5, 0, 0, 0, 0, 0], [0, 0, 0, 1], 0.002)
    assert f.sensor_zeroings == 0
    np.testing.assert_array_equal(f.bias, rest)


def test_sensor_was_zeroed_needs_a_step_to_about_zero_and_a_bias_past_the_band():
    rest = [0, 0, 8.0, 0, 0, 0]
    assert sensor_was_zeroed([0, 0, 8.0, 0, 0, 0], [0, 0, 0.3, 0, 0, 0], rest, 2.5, 0.05)
    assert not sensor_was_zeroed([0, 0, 2.0, 0, 0, 0], [0, 0, 0.3, 0, 0, 0], rest, 2.5, 0.05)   # no step
    assert not sensor_was_zeroed([0, 0, 8.0, 0, 0, 0], [0, 0, 3.0, 0, 0, 0], rest, 2.5, 0.05)   # not zero
    assert not sensor_was_zeroed([0, 0, 8.0, 0, 0, 0], [0, 0, 0.3, 0, 0.2, 0], rest, 2.5, 0.05)  # torque left
    assert not sensor_was_zeroed([0, 0, 8.0, 0, 0, 0], [0, 0, 0.3, 0, 0, 0], [0, 0, 2.0, 0, 0, 0.04], 2.5, 0.05)
