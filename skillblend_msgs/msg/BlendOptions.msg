# How consecutive skills are joined.
bool parabolic_blend       # LSPB blends at the junctions
int32 blend_window         # samples replaced each side of a junction, 0 = default 20
bool gmr_tolerance         # close small gaps inside the GMR skill's covariance tube
bool qp_transition         # bridge larger gaps with a QP transition
bool time_parameterize     # retime transfers and blends as fast as the limits allow
float64 velocity_scale     # fraction of the UR5e joint velocity limits in use, 0 = default
float64 acceleration_scale # fraction of the UR5e joint acceleration limits in use, 0 = default
float64 jerk_scale         # fraction of the UR5e joint jerk limits (ur5e.JERK_LIMITS) in use, 0 = default
bool retime_skills         # play each skill along its learned path faster, at its own taught peak |qdd| and jerk (capped by the scales set here), joined where that is shortest (within the blend node's corner_tolerance); false = taught timing
