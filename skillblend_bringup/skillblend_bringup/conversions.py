"""Task dataclasses <-> skillblend messages (no rclpy)."""
import dataclasses

from skillblend_msgs.msg import BlendOptions, SkillStep


def step_to_msg(step):
    """A :class:`~skillblend_bringup.task.Step` as skillblend_msgs/SkillStep."""
    return SkillStep(skill=step.skill, method=step.method, start=list(step.start), goal=list(step.goal),
                     duration=float(step.duration), dwell=float(step.dwell), gripper=step.gripper)


def options_to_msg(options):
    """SequenceOptions -> BlendOptions (its message fields; the rest are the blend node's parameters)."""
    fields = BlendOptions.get_fields_and_field_types()
    return BlendOptions(**{k: v for k, v in dataclasses.asdict(options).items() if k in fields})


def metrics_to_dict(msg):
    """TrajectoryMetrics message -> plain dict (lists for per-joint figures)."""
    return {
        'duration': msg.duration,
        'peak_velocity': list(msg.peak_velocity),
        'peak_acceleration': list(msg.peak_acceleration),
        'peak_jerk': list(msg.peak_jerk),
        'rms_acceleration': msg.rms_acceleration,
        'rms_jerk': msg.rms_jerk,
        'max_velocity_jump': msg.max_velocity_jump,
        'n_points': msg.n_points,
    }
