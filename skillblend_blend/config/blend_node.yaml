blend:
  ros__parameters:
    dt: 0.002                    # sample period of planning, the limit checks and execution [s]
    generate_dt: 0.01            # sample period asked of /lfd/generate_skill [s]; skills are resampled to dt
                                 #   by a C2 cubic spline (1 urad from generating at dt, a fifth of the message)
    trajectory_dt: 0.01          # [s] between the points of the returned trajectory, a multiple of dt (each with
                                 #   positions, velocities, accelerations; the driver interpolates); 0 = every dt
    defaults:
      blend_window: 20           # samples replaced each side of a junction [1] (BlendOptions 0 = this)
      velocity_scale: 0.33422538049298023  # fraction of the UR5e joint velocity limits [1]: 1.05 rad/s (UR movej)
      acceleration_scale: 0.10026761414789406  # fraction of the UR5e acceleration limits [1]: 1.4 rad/s^2 (UR movej)
      jerk_scale: 0.02005352282957881  # fraction of the UR5e jerk limits [1]: 1.4 rad/s^3
                                 #   (defaults documented in skillblend_blend.time_parameterization)
    join: jerk_limited           # junction method: jerk_limited (C2, Ruckig), qp_tube (C2, min-jerk QP inside the GMR tube) or lspb (the study's LSPB + QP, C1)
    path_tolerance: 0.002        # how far a join may leave the skill samples it replaces [rad]
    corner_tolerance: 0.02       # with retime_skills: how far a join may cut the corner of the path it replaces [rad]
    lspb:
      max_gap: 0.15              # largest joint gap bridged by an LSPB; larger gaps get a QP transition [rad]
    gmr:
      window: 150                # samples a GMR skill may bend toward its neighbour [1]
      confidence: 0.95           # probability of the GMR band a bent sample stays in (chi-square, 1 dof) [1]
    qp:
      solver: clarabel           # qpsolvers solver: clarabel (measured fastest) or osqp (eps 1e-6, polished)
      knot_dt: 0.02              # QP knot spacing, resampled to dt by a clamped cubic spline [s]
    timeouts:
      service_wait: 10.0         # wait for a server (lfd, driver) to appear [s]
      generate: 20.0             # one /lfd/generate_skill call [s]
      execute: 600.0             # one /driver/execute_trajectory goal [s]
      gripper: 10.0              # one /driver/set_gripper call [s]
