"""Every skillblend interface builds, imports, and has the contracted fields and types."""
import importlib

import pytest

CONTRACT = {
    'msg/SkillStep': {'skill': 'string', 'method': 'string', 'start': 'sequence<double>',
                      'goal': 'sequence<double>', 'duration': 'double', 'dwell': 'double', 'gripper': 'string'},
    'msg/BlendOptions': {'parabolic_blend': 'boolean', 'blend_window': 'int32', 'gmr_tolerance': 'boolean',
                         'qp_transition': 'boolean', 'time_parameterize': 'boolean', 'velocity_scale': 'double',
                         'acceleration_scale': 'double'},
    'msg/TrajectoryMetrics': {'duration': 'double', 'peak_velocity': 'sequence<double>',
                              'peak_acceleration': 'sequence<double>', 'peak_jerk': 'sequence<double>',
                              'rms_acceleration': 'double', 'rms_jerk': 'double', 'max_velocity_jump': 'double',
                              'n_points': 'uint32'},
    'msg/SkillInfo': {'name': 'string', 'methods': 'sequence<string>', 'n_demos': 'uint32', 'dof': 'uint32',
                      'space': 'string', 'duration': 'double'},
    'srv/LearnSkill.Request': {'skill': 'string', 'method': 'string', 'demos': 'sequence<string>',
                               'space': 'string', 'n_basis': 'int32', 'n_components': 'int32',
                               'trim_idle': 'boolean'},
    'srv/LearnSkill.Response': {'success': 'boolean', 'message': 'string', 'info': 'skillblend_msgs/SkillInfo',
                                'reproduction_rmse': 'double'},
    'srv/GenerateSkill.Request': {'skill': 'string', 'method': 'string', 'start': 'sequence<double>',
                                  'goal': 'sequence<double>', 'duration': 'double', 'dt': 'double'},
    'srv/GenerateSkill.Response': {'success': 'boolean', 'message': 'string',
                                   'trajectory': 'trajectory_msgs/JointTrajectory',
                                   'covariance': 'sequence<double>'},
    'srv/ListSkills.Response': {'skills': 'sequence<skillblend_msgs/SkillInfo>'},
    'srv/SequenceSkills.Request': {'steps': 'sequence<skillblend_msgs/SkillStep>',
                                   'start_configuration': 'sequence<double>',
                                   'end_configuration': 'sequence<double>',
                                   'options': 'skillblend_msgs/BlendOptions', 'execute': 'boolean'},
    'srv/SequenceSkills.Response': {'success': 'boolean', 'message': 'string',
                                    'trajectory': 'trajectory_msgs/JointTrajectory',
                                    'metrics': 'skillblend_msgs/TrajectoryMetrics',
                                    'unblended_metrics': 'skillblend_msgs/TrajectoryMetrics'},
    'srv/StartRecording.Request': {'skill': 'string', 'demo_id': 'string'},
    'srv/StartRecording.Response': {'success': 'boolean', 'message': 'string', 'bag_path': 'string'},
    'srv/StopRecording.Response': {'success': 'boolean', 'message': 'string', 'bag_path': 'string',
                                   'n_samples': 'uint32', 'duration': 'double'},
    'srv/SetGripper.Request': {'position': 'double'},
    'srv/SetGripper.Response': {'success': 'boolean', 'message': 'string'},
    'action/ExecuteTrajectory.Goal': {'trajectory': 'trajectory_msgs/JointTrajectory'},
    'action/ExecuteTrajectory.Result': {'success': 'boolean', 'message': 'string', 'max_tracking_error': 'double',
                                        'goal_error': 'double', 'goal_tolerance': 'double'},
    'action/ExecuteTrajectory.Feedback': {'progress': 'double', 'time_from_start': 'double',
                                          'tracking_error': 'double', 'speed_scaling': 'double'},
    'msg/RobotStatus': {'robot_mode': 'int8', 'safety_mode': 'int8', 'program_running': 'boolean',
                        'speed_scaling': 'double', 'connected': 'boolean', 'ready': 'boolean', 'fault': 'string'},
    'srv/SetSimFault.Request': {'fault': 'string', 'active': 'boolean'},
    'srv/SetSimFault.Response': {'success': 'boolean', 'message': 'string', 'sim_time': 'double'},
}


def _resolve(name):
    kind, rest = name.split('/')
    type_name, _, part = rest.partition('.')
    module = importlib.import_module(f'skillblend_msgs.{kind}')
    cls = getattr(module, type_name)
    return getattr(cls, part) if part else cls


@pytest.mark.parametrize('name', sorted(CONTRACT))
def test_interface_has_contracted_fields(name):
    cls = _resolve(name)
    fields = cls.get_fields_and_field_types()
    for field, field_type in CONTRACT[name].items():
        assert field in fields, f'{name} lacks {field}'
        assert fields[field] == field_type, f'{name}.{field} is {fields[field]}, contract says {field_type}'
    cls()  # constructible with defaults


def test_every_interface_file_is_generated():
    import pathlib

    root = pathlib.Path(__file__).resolve().parent.parent / 'skillblend_msgs'
    for kind in ('msg', 'srv', 'action'):
        module = importlib.import_module(f'skillblend_msgs.{kind}')
        for path in (root / kind).glob(f'*.{kind}'):
            assert hasattr(module, path.stem), f'{path.name} was not generated'
