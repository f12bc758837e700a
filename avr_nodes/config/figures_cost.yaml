# Issue 18 (beyond the paper, its future work "action costs"): the figures set of scenario 6.2 (2-D), with the
# price of arm travel in the reward and gamma > 0. Everything else is figures.yaml's. A file scenario: give its
# path (experiment --scenario avr_nodes/config/figures_cost.yaml --policies rl,info_gain,info_gain_cost). Its model
# cache is keyed by this file's name, so the first run builds the figures model again (minutes).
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
    # PCA N_c: the paper tests 5 and 20; 5 leading components do not resolve the items (docs/results/RESULTS.md)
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
    # learning: class certainty reward, N_R = 50, T_max = 8
    reward: class_certainty
    action_cost: 0.0
    # issue 18: the moves are executed by the shipped Panda and turntable; each radian of joint travel (sum over
    # the seven arm joints and the turntable of |delta q|) costs lambda = 0.1 reward units (class_certainty
    # rewards are 0.25..1 per view; a move costs 0.5..4 rad, so 0.05..0.4). The sweep in
    # docs/results/figures_cost/NOTES.md (0.02-0.2, N_R 25): the best 0.75 x info_gain's travel at 97.0 %.
    arm: panda_turntable
    travel_cost_per_rad: 0.1
    # the learned policy prices its own move (core.policy.kernel_q, "The price of motion"); the moves shorter than
    # this are left out: with a price, Eq. 22 otherwise prefers repeating the view it has (docs/policy.md)
    min_move_deg: 45.0
    # gamma > 0: the learned policy can trade a costly move now against fewer views later
    gamma: 0.5
    # D in tenths of a nat of the EKL (ekl_distance_scale: 10, docs/policy.md): D = 20 is the D = 2 nats shipped
    # before the unit changed (the same kernel)
    ekl_distance_scale: 10.0
    kernel_width_d: 20.0
    # pessimistic pseudo-pair in Q-hat (0: Eq. 22 exactly; see core/policy.py)
    q_prior_weight: 0.01
    ekl: fast
    ekl_azimuth_step_deg: 5.0
    ekl_elevation_step_deg: 5.0
    parzen_bandwidth_deg: 0.0
    # N_R: 50 random training episodes per class (figures: 25); with 25 the priced policy travelled 0.75 x
    # info_gain's, with 50 0.69 x (docs/results/figures_cost/NOTES.md)
    n_train_episodes: 50
    # training episodes end at the class certainty, rewards counted by their shortfall (core.training): on seed 0
    # the learned policy travelled 3.89 rad (0.60 x info_gain's) at 96.5 % at T_max against 4.48 rad at 97.0 %
    # under t_max (docs/results/figures_cost/shortfall/, a tuning seed); t_max: the behaviour before
    train_returns: terminal_shortfall
    t_max: 8
    certainty_threshold: 0.9
    policy: rl
    seed: 0
