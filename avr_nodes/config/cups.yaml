# Scenario 6.1 of the paper: four synthetic cups (A/B on one side, 1/2 on the other), 1-D planning on a
# circle around the object. ROS 2 parameter file: the nodes take it with --params-file; the core reads it
# with avr_nodes.core.scenario.Scenario.load("cups").
/**:
  ros__parameters:
    object_set: cups
    dims: 1
    image_width: 64
    image_height: 64
    fov_deg: 30.0
    radius: 0.40
    fixed_elevation_deg: 20.0
    elevation_min_deg: 10.0
    elevation_max_deg: 80.0
    background: uniform
    object_shift_px: 0.0
    # model: 360 views per class, N_c = 10 eigenfeatures, Gaussian statistics (Eq. 6) from 30 noisy copies per
    # view (10 copies under-estimate the 10x10 covariances and gave wrong-certain episodes)
    model_azimuth_step_deg: 1.0
    model_elevation_step_deg: 5.0
    features: pca
    n_components: 10
    wavelet_shift_step_px: 0
    likelihood: gaussian
    gibbs_mu: 0.0
    n_noisy: 30
    model_noise_sigma: 0.02
    model_max_shift_px: 1
    image_noise_sigma: 0.0
    # fusion: M = 1440 particles (1 degree per class), sigma_1 = 1 degree
    n_particles: 1440
    motion_sigma_deg: 1.0
    # learning: entropy reward (Eq. 33), N_R = 10 episodes per class, T_max = 8
    reward: entropy
    action_cost: 0.0
    gamma: 0.0
    # D on this implementation's EKL scale (with the 20-degree window below: the nearest stored pair of a move
    # is at EKL ~ 0-2, unrelated states at ~ 20-30); D = 2..5 measured equivalent, D >= 10 lets the many
    # unrelated pairs wash Q-hat out (docs/policy.md)
    kernel_width_d: 3.0
    # pessimistic pseudo-pair in Q-hat (0: Eq. 22 exactly; see core/policy.py and docs/policy.md)
    q_prior_weight: 0.01
    ekl: fast
    ekl_azimuth_step_deg: 1.0
    ekl_elevation_step_deg: 5.0
    # Parzen window of the EKL states (degrees). Departure from the paper (0 = automatic: the particle spacing,
    # 1 degree here): after one view the cups' beliefs are peaks of a few degrees, so at a 1-degree window a move's
    # shifted state is near a stored pair only when their peaks coincide within ~2 degrees; the 280 random-move
    # pairs leave most moves without a near pair and Q-hat is the prior (measured: rl 3.4 views, random 3.2).
    # 20 degrees (about the spacing of the stored post-move poses of one class, well below the imprints' 150-degree
    # windows) makes the EKL grow smoothly with the pose offset: rl 2.08 views, 97 % at t = 2 (docs/policy.md).
    parzen_bandwidth_deg: 20.0
    n_train_episodes: 10
    t_max: 8
    certainty_threshold: 0.9
    policy: rl
    seed: 0
