# Scenario 6.2 of the paper: four toy figures (with quiver, lamp, both, none), 2-D planning on the
# hemisphere band, Gibbs likelihood, class-certainty reward (Eq. 37), noisy images. Figures geometry
# version 3 (the simulation package's object sets): the quiver shows from the back half only, the lamp from the front half only.
/**:
  ros__parameters:
    object_set: figures
    dims: 2
    image_width: 64
    image_height: 64
    fov_deg: 30.0
    radius: 0.40
    fixed_elevation_deg: 30.0
    elevation_min_deg: 10.0
    elevation_max_deg: 80.0
    background: uniform
    object_shift_px: 0.0
    # model: every other view of the paper's 1.125-degree grid in azimuth (160 views); 2.5 degrees in elevation
    model_azimuth_step_deg: 2.25
    model_elevation_step_deg: 2.5
    features: pca
    # PCA N_c: the paper tests 5 and 20; 5 leading components do not resolve the items (one view 27.5 %);
    # 5 with between_class_components: 3 do (docs/your-objects.md; one view 44.5 %, docs/results/RESULTS.md)
    n_components: 20
    wavelet_shift_step_px: 0
    likelihood: gibbs
    # Eq. 5's mu for N_c = 20, calibrated (core.likelihood.estimate_gibbs_mu, "calibrated") on 200 training-side
    # views at random continuous poses with the image noise below (tools/quality/figures_quality.py --scenario-mu;
    # N_c = 5 gives 0.0508; geometry 2 gave 0.0272 and 0.0558). 0 calibrates it at start-up on 80 training
    # views (Pipeline.gibbs_mu; summaries record it).
    gibbs_mu: 0.0264
    n_noisy: 0
    model_noise_sigma: 0.02
    model_max_shift_px: 1
    image_noise_sigma: 12.0
    # fusion: M = 6720 particles (1680 per class), sigma = 1 degree per axis
    n_particles: 6720
    motion_sigma_deg: 1.0
    # learning: class certainty reward, N_R = 25, T_max = 8
    reward: class_certainty
    action_cost: 0.0
    gamma: 0.0
    # D in tenths of a nat of the EKL (ekl_distance_scale: 10, the unit in which the paper's D range 2..50 works;
    # docs/policy.md): D = 20 is the D = 2 nats shipped before the unit changed (the same kernel)
    ekl_distance_scale: 10.0
    kernel_width_d: 20.0
    # pessimistic pseudo-pair in Q-hat (0: Eq. 22 exactly; see core/policy.py)
    q_prior_weight: 0.01
    ekl: fast
    ekl_azimuth_step_deg: 5.0
    ekl_elevation_step_deg: 5.0
    parzen_bandwidth_deg: 0.0
    n_train_episodes: 25
    # training episodes end at the class certainty (the paper's termination in training, 2.1 and 6.2), each reward
    # counted by its shortfall from the goal (core.training): on the tuning seed 0 the gamma = 1 row went from 16-18
    # undecided of 200 under "terminal" to 0-2 (docs/policy.md, "Counting by the shortfall"); with gamma = 0 the
    # moves are those of "terminal". t_max: every training episode to T_max, the behaviour before
    train_returns: terminal_shortfall
    t_max: 8
    certainty_threshold: 0.9
    policy: rl
    seed: 0
