"""A real round trip through the skillblend nodes as separate processes over rclpy.

Demo bags on disk -> /lfd/learn_skill (custom service) -> /lfd/generate_skill -> the trajectory
executed by /driver/execute_trajectory (custom action) on the MuJoCo UR5e -> the arm ends at the
skill's goal, as measured on /joint_states.
"""
import numpy as np
import rclpy
from rclpy.action import ActionClient
from ros_testing import call_service, wait_for

from skillblend_driver import ur5e
from skillblend_driver.conversions import joint_trajectory_to_arrays
from skillblend_lfd.bag_io import write_demo_bag
from skillblend_msgs.action import ExecuteTrajectory
from skillblend_msgs.srv import GenerateSkill, LearnSkill, ListSkills


def _synthetic_demos(folder, n=3):
    """Three demos of a smooth joint move from HOME (minimum-jerk, small per-demo offsets)."""
    t = np.arange(0.0, 2.0, 0.002)
    s = (t / t[-1])[:, None]
    s = 10 * s**3 - 15 * s**4 + 6 * s**5
    move = np.array([0.3, -0.2, 0.25, 0.1, -0.15, 0.2])
    goals = []
    for i in range(n):
        goal = ur5e.HOME + move * (1.0 + 0.03 * i)
        write_demo_bag(folder / f'demo_{i}', t, ur5e.HOME + s * (goal - ur5e.HOME), skill='reach', demo_id=str(i))
        goals.append(goal)
    return np.array(goals)


def test_learn_generate_execute_across_real_nodes(tmp_path, launch_node, ros_node):
    data = tmp_path / 'data'
    (data / 'demos').mkdir(parents=True)
    goals = _synthetic_demos(data / 'demos')
    launch_node('skillblend_lfd', 'lfd', {'data_dir': str(data), 'skill_dir': str(data / 'skills')})
    launch_node('skillblend_driver', 'driver', {'backend': 'sim', 'sim.real_time': False})

    learn = ros_node.create_client(LearnSkill, '/lfd/learn_skill')
    res = call_service(ros_node, learn, LearnSkill.Request(skill='reach', method='dmp', demos=[str(data / 'demos')],
                                                             space='joint'))
    assert res.success, res.message
    assert res.info.name == 'reach' and res.info.dof == 6 and res.info.n_demos == 3
    assert res.reproduction_rmse < 0.05  # rad, against demos spanning ~0.3 rad

    listed = call_service(ros_node, ros_node.create_client(ListSkills, '/lfd/list_skills'), ListSkills.Request())
    assert [s.name for s in listed.skills] == ['reach']

    gen = call_service(ros_node, ros_node.create_client(GenerateSkill, '/lfd/generate_skill'),
                       GenerateSkill.Request(skill='reach', method='dmp', dt=0.002))
    assert gen.success, gen.message
    t, q, qd, qdd = joint_trajectory_to_arrays(gen.trajectory)
    assert qd is not None and qdd is not None
    np.testing.assert_allclose(q[0], ur5e.HOME, atol=1e-3)
    # DMP converges to the demo's goal: one of the three (the representative one)
    assert np.min(np.abs(goals - q[-1]).max(axis=1)) < 0.01

    client = ActionClient(ros_node, ExecuteTrajectory, '/driver/execute_trajectory')
    assert client.wait_for_server(timeout_sec=30.0)
    feedback = []
    send = client.send_goal_async(ExecuteTrajectory.Goal(trajectory=gen.trajectory),
                                  feedback_callback=lambda m: feedback.append(m.feedback.progress))
    rclpy.spin_until_future_complete(ros_node, send, timeout_sec=10.0)
    handle = send.result()
    assert handle.accepted
    done = handle.get_result_async()
    rclpy.spin_until_future_complete(ros_node, done, timeout_sec=60.0)
    result = done.result().result
    assert result.success, result.message
    assert result.max_tracking_error < 0.01
    assert feedback and max(feedback) <= 1.0

    from sensor_msgs.msg import JointState

    states = []
    ros_node.create_subscription(JointState, '/joint_states', states.append, 10)
    assert wait_for(lambda: states, ros_node, timeout=10.0)
    index = {name: i for i, name in enumerate(states[-1].name)}
    q_final = np.array([states[-1].position[index[n]] for n in ur5e.JOINT_NAMES])
    np.testing.assert_allclose(q_final, q[-1], atol=5e-3)
