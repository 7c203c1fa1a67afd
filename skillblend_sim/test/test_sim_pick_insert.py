"""The peg is picked at B, carried, inserted into A's horizontal hole and extracted, by script."""
import numpy as np
import pytest
import scripted_task as task_script
from scipy.spatial.transform import Rotation

from skillblend_sim import cell
from skillblend_sim.sim_backend import SimBackend


def _in_hole(peg, hole):
    """(depth of the peg tip along the hole axis [m], distance from the axis [m], axis angle [rad])."""
    position, quaternion = peg
    offset = position - hole.position
    along = offset @ hole.axis
    across = np.linalg.norm(offset - along * hole.axis)
    angle = np.arccos(np.clip(Rotation.from_quat(quaternion).apply([0, 0, 1]) @ hole.axis, -1, 1))
    return along, across, angle


@pytest.mark.parametrize('offset', [(0.0, 0.0, 0.0), (0.03, 0.0, -0.02)])
def test_peg_is_picked_inserted_into_a_and_extracted(offset):
    backend = SimBackend(object_a_offset=offset)
    backend.connect()
    geometry = backend.geometry
    segments = task_script.reference_task(geometry)
    trace = {}
    errors = []

    def on_step(name, k, q):
        errors.append(np.abs(backend.read_state().q - q).max())
        trace.setdefault(name, []).append((backend.object_poses()['peg'][0], backend.read_state().tcp_position))

    by_name = {s.name: s for s in segments}
    start = backend.object_poses()['peg']
    assert _in_hole(start, geometry.object_b)[0] == pytest.approx(cell.HOLE_DEPTH_B, abs=1e-3)
    task_script.run(backend, [by_name[n] for n in ('to_above_b', 'up_b', 'grasp', 'down_b',
                                                   'transfer', 'insert_a')], on_step)
    inserted = backend.object_poses()['peg']
    along, across, angle = _in_hole(inserted, geometry.object_a)
    assert along == pytest.approx(cell.INSERT_DEPTH_A, abs=0.005)
    assert across < cell.HOLE_CLEARANCE + 1e-3
    assert angle < 0.05
    # Carried, not teleported: the peg followed the flange during the transfer, at a fixed offset
    # (the grasp), and its path is continuous (no jump bigger than the flange's own steps).
    pegs = np.array([p for p, _ in trace['transfer']])
    flanges = np.array([f for _, f in trace['transfer']])
    distance = np.linalg.norm(pegs - flanges, axis=1)
    assert distance.max() - distance.min() < 2e-3
    assert np.abs(distance.mean() - (cell.TOOL_LENGTH + cell.PEG_GRASP_TO_TIP)) < 5e-3
    assert np.linalg.norm(np.diff(pegs, axis=0), axis=1).max() < 0.01
    assert np.linalg.norm(pegs[-1] - pegs[0]) > 0.3
    # The gripper holds it (closed on the peg's diameter, not fully closed).
    assert 0.05 < backend.read_state().gripper < 0.5
    # The grasped peg's weight shows on the F/T sensor (environment pulls the tool down).
    assert backend.read_state().wrench[2] == pytest.approx(-cell.PEG_MASS * 9.81, abs=0.2)

    task_script.run(backend, [by_name['extract_a']], on_step)
    along, across, _ = _in_hole(backend.object_poses()['peg'], geometry.object_a)
    assert along == pytest.approx(-cell.APPROACH_DISTANCE_A, abs=0.005)
    assert max(errors) <= 0.01


def test_a_misaligned_peg_is_stopped_by_the_wall_and_the_sensor_feels_it():
    # Script the task for object A 6 mm to the side of where it is: the peg tip meets A's face
    # (beyond the clearance), the wall stops it, and the F/T sensor reads the push back.
    backend = SimBackend()
    backend.connect()
    wrong = cell.CellGeometry((0.006, 0.0, 0.0))
    segments = {s.name: s for s in task_script.reference_task(wrong)}
    task_script.run(backend, [segments[n] for n in ('to_above_b', 'up_b', 'grasp', 'down_b', 'transfer')])
    a = wrong.object_a
    push = wrong.flange_for_tip(a.position + 0.004 * a.axis, a.axis)
    start = wrong.flange_approach_a()
    path = cell.joint_path(*cell.straight_path(start, push, 50), segments['transfer'].q[-1])
    task_script.run(backend, [task_script.Segment('push', task_script.resample(path, 1.0))])
    for _ in range(100):
        backend.hold()
        backend.wait_period()
    true_a = backend.geometry.object_a
    along, across, _ = _in_hole(backend.object_poses()['peg'], true_a)
    assert along < 1e-3
    # Off the axis by more than the clearance: the peg overlaps the wall in front of it.
    assert across > cell.HOLE_CLEARANCE + 0.002
    assert backend.read_state().wrench[:3] @ true_a.axis < -5.0


def test_ft_noise_is_seeded():
    readings = []
    for _ in range(2):
        backend = SimBackend(seed=3, ft_noise=0.5)
        backend.connect()
        readings.append(np.array([backend.read_state().wrench for _ in range(200)]))
    np.testing.assert_array_equal(readings[0], readings[1])
    assert readings[0][:, :3].std() == pytest.approx(0.5, rel=0.2)
