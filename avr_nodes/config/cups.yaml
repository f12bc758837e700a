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
    # D on this implementation's EKL scale (similar states: EKL ~ 1-3); the paper found D uncritical
    kernel_width_d: 3.0
    # pessimistic pseudo-pair in Q-hat (0: Eq. 22 exactly; see core/policy.py)
    q_prior_weight: 0.01
    ekl: fast
    ekl_azimuth_step_deg: 1.0
    ekl_elevation_step_deg: 5.0
    parzen_bandwidth_deg: 0.0
    n_train_episodes: 10
    t_max: 8
    certainty_threshold: 0.9
    policy: rl
    seed: 0
