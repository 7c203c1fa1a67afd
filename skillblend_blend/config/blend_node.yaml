blend:
  ros__parameters:
    dt: 0.002                    # sample period of generation (asked of /lfd/generate_skill), planning,
                                 #   the limit checks and execution [s]
    trajectory_dt: 0.01          # [s] between the points of the returned trajectory, a multiple of dt (each with
                                 #   positions, velocities, accelerations; the driver interpolates); 0 = every dt
    defaults:
      blend_window: 20           # samples replaced each side of a junction [1] (BlendOptions 0 = this)
      velocity_scale: 0.5        # fraction of the UR5e joint velocity limits [1]
      acceleration_scale: 0.3    # fraction of the UR5e joint acceleration limits [1] (transfers peak here)
    lspb:
      max_gap: 0.15              # largest joint gap bridged by an LSPB; larger gaps get a QP transition [rad]
    gmr:
      window: 150                # samples a GMR skill may bend toward its neighbour [1]
      confidence: 0.95           # Mahalanobis tube probability (chi-square quantile, 6 dof) [1]
    qp:
      solver: clarabel           # qpsolvers solver: clarabel (measured fastest) or osqp (eps 1e-6, polished)
      knot_dt: 0.02              # QP knot spacing, resampled to dt by a clamped cubic spline [s]
    timeouts:
      service_wait: 2.0          # wait for a server (lfd, driver) to appear [s]
      generate: 20.0             # one /lfd/generate_skill call [s]
      execute: 600.0             # one /driver/execute_trajectory goal [s]
      gripper: 10.0              # one /driver/set_gripper call [s]
