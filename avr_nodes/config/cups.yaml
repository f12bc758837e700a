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
    # D and its unit. The kernel of Eq. 31 sees the EKL distances in tenths of a nat (ekl_distance_scale: 10): a
    # declared change of units, in which the paper's D range 2..50 works (Table 1 at 250 per class, seed 0:
    # 93.9-96.8 % at t = 2 over the whole grid, docs/results/cups_table1_scale10_terminal/). D = 30 here is the
    # D = 3 nats the scenario shipped with before the unit changed (the same kernel; with the 30-degree window
    # below a move's nearest stored pair is at EKL ~ 0-2 nats, unrelated states at ~ 20-30; docs/policy.md).
    # ekl_distance_scale: 1 and kernel_width_d: 3 give the old units back.
    ekl_distance_scale: 10.0
    kernel_width_d: 30.0
    # no pseudo-pair: the paper's Eq. 22 exactly (measured equal to 0.01 with the window below; the pseudo-pair
    # was needed only against the 1-degree window's extrapolation; see core/policy.py and docs/policy.md)
    q_prior_weight: 0.0
    ekl: fast
    ekl_azimuth_step_deg: 1.0
    ekl_elevation_step_deg: 5.0
    # Parzen window of the EKL states (degrees). Departure from the paper (0 = automatic: the particle spacing,
    # 1 degree here): after one view the cups' beliefs are peaks of a few degrees, so at a 1-degree window a move's
    # shifted state is near a stored pair only when their peaks coincide within ~2 degrees; the 280 random-move
    # pairs leave most moves without a near pair and Q-hat is the prior (measured: rl 3.4 views, random 3.2).
    # 30 degrees (the order of the spacing of the stored post-move poses of one ambiguity set, well below the
    # imprints' 150-degree windows) makes the EKL grow smoothly with the pose offset: rl 2.08 views, 95-98 % at
    # t = 2 for gamma 0 / 0.5 / 1 at D 3 nats (20 degrees: the same at gamma 0 and 0.5, worse at gamma 1; docs/policy.md)
    parzen_bandwidth_deg: 30.0
    n_train_episodes: 10
    # training episodes end at the class certainty, as the paper's termination does in training (sections 2.1
    # and 6.2); with the entropy reward the shortfall rule is the same as "terminal" (core.training). train_returns:
    # t_max (every training episode to T_max) is the behaviour before, for comparison: at the grid's D it fails
    # 10 of Table 1's 15 cells (docs/results/cups_full_250/).
    train_returns: terminal_shortfall
    t_max: 8
    certainty_threshold: 0.9
    policy: rl
    seed: 0
