# Node `operator` (skillblend_sim): the simulated person who hand-guides the arm in sim.
operator:
  ros__parameters:
    rate: 100.0                 # [Hz] /sim/external_wrench publication rate (a hand is slower)
    start_tolerance: 0.02       # [m] the flange must be this close to the path start
    pose_timeout: 2.0           # [s] abort when /tcp_pose is older than this (a stall only pauses the arm: the driver drops a stale push after 50 ms)
    object_a_offset: [0.0, 0.0, 0.0]   # [m] object A's displacement (moves the A paths)
    pose_period: 0.002          # [s] sim time per /tcp_pose message: the hand's clock counts poses
                                # (keeps pace with a sim slower than real time); 0 = wall clock
    path_points: 200            # waypoints per path
    durations:                  # [s] nominal duration per path
      up_b: 6.0
      down_b: 3.0
      insert_a: 4.0
      extract_a: 4.0
    hand:
      stiffness: 400.0          # [N/m] pull toward the moving target
      damping: 60.0             # [N s/m]
      feedforward_damping: 25.0 # [N s/m] the admittance damping the person feels
      feedforward_dead_band: 2.5  # [N] extra push through the F/T dead band
      feedforward_mass: 10.0    # [kg] the mass the person feels
      feedforward_force: 0.2    # [N] the dead-band push fades in over this
      rot_stiffness: 5.0        # [N m/rad]
      rot_damping: 0.5          # [N m s/rad]
      max_force: 40.0           # [N] hand saturation
      max_torque: 3.0           # [N m]
      settle_time: 1.0          # [s] longest hold at the end before letting go
      settle_tolerance: 0.002   # [m] let go once this close to the end
      velocity_cutoff: 20.0     # [Hz] low-pass on the measured flange velocity
    variation:
      speed_min: 0.85           # speed factor range between repetitions
      speed_max: 1.15
      max_offset: 0.003         # [m] lateral offset at mid-path (0 at both ends; x 0.3 on the A paths)
      max_pauses: 2             # hesitation pauses per demo
      pause_min: 0.2            # [s]
      pause_max: 0.6            # [s]
      noise_force: 0.3          # [N] white noise std on the applied force
      noise_torque: 0.005       # [N m]
