# Smoothness and timing figures of a joint trajectory.
float64 duration            # [s]
float64[] peak_velocity     # [rad/s] per joint, max |qd|
float64[] peak_acceleration # [rad/s^2] per joint, max |qdd|
float64[] peak_jerk         # [rad/s^3] per joint, max |qddd|
float64 rms_acceleration    # [rad/s^2] RMS of ||qdd||
float64 rms_jerk            # [rad/s^3] RMS of ||qddd||
float64 max_velocity_jump   # [rad/s] largest sample-to-sample ||delta qd||
uint32 n_points
