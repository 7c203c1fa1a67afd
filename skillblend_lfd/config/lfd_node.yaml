# Parameters of the lfd node (ros2 run skillblend_lfd lfd --ros-args --params-file lfd_node.yaml).
lfd:
  ros__parameters:
    skill_dir: skills          # skill library folder (relative to the working directory), created if missing
    data_dir: ""               # the only folder demo bags may be read from; empty = reading demos is refused
    seed: 0                    # [1] seed of the GMM k-means++ initialisation (results are deterministic per seed)
    dmp:
      n_basis: 20              # [1] basis functions per dimension (request n_basis 0 uses this)
      alpha_y: 48.0            # [1] transformation-system gain
      beta_y: 12.0             # [1] = alpha_y / 4: critically damped
      alpha_x: 4.605170185988091  # [1] canonical decay, -ln(0.01): x(tau) = 0.01
    gmm:
      n_components: 8          # [1] K (request n_components 0 uses this)
      bic: false               # choose K by BIC among bic_candidates when the request leaves K at 0
      bic_candidates: [2, 4, 6, 8, 10, 12]   # [1]
    gmr:
      dtw: false               # GMR input phase by DTW alignment to the medoid demo (else t / duration per demo)
    trim:
      threshold: 0.002         # [rad] a sample is idle while within this of the demo's first / last pose
    smoothing:
      time_constant: 0.25      # [s] minimum-jerk smoothing of learned skills (cut-off 1 / (2 pi T) = 0.64 Hz; 0 = off);
                               # trim_idle keeps this much rest at each end
