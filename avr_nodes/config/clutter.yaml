# Scenario 6.3 of the paper: ten real-world objects, 2-D planning, local wavelet features with the
# 25-shift search (offsets {-2..2} x step per axis; the paper's {-16,-8,0,8,16} px at 256 x 256),
# Gibbs likelihood; trained on plain views, evaluated on a cluttered background with slight translation.
/**:
  ros__parameters:
    object_set: objects10
    dims: 2
    image_width: 64
    image_height: 64
    fov_deg: 30.0
    radius: 0.40
    fixed_elevation_deg: 30.0
    elevation_min_deg: 10.0
    elevation_max_deg: 80.0
    background: mild
    object_shift_px: 8.0
    # model: 36 views in azimuth x 8 in elevation per object (2880 entries). The 4.5 x 3.5 deg grid
    # (80 x 21) gave no better one-view rate and costs ~6x per likelihood (tools/quality/README.md).
    model_azimuth_step_deg: 10.0
    model_elevation_step_deg: 10.0
    features: wavelet
    n_components: 10
    wavelet_shift_step_px: 2
    likelihood: gibbs
    # calibrated (estimate_gibbs_mu, "calibrated") on 360 labelled views at random poses, uniform + mild +
    # heavy with the object shift, clutter layouts 1 and 2 (the evaluation uses layout 0): one mu for every
    # background, since the system does not know which it meets (tools/quality/objects10_quality.py
    # --scenario clutter; docs/results/clutter/NOTES.md). Re-calibrate after any change of grid, size or features.
    gibbs_mu: 0.0045
    n_noisy: 0
    model_noise_sigma: 0.02
    model_max_shift_px: 1
    image_noise_sigma: 0.0
    # fusion: M = 1200 particles, sigma = 1 degree per axis
    n_particles: 1200
    motion_sigma_deg: 1.0
    # learning: entropy reward, N_R = 50, T_max = 6, D = 10, gamma = 0
    reward: entropy
    action_cost: 0.0
    gamma: 0.0
    # D in tenths of a nat of the EKL (ekl_distance_scale: 10, docs/policy.md): D = 100 is the D = 10 nats shipped
    # before the unit changed (the same kernel; not re-tuned in the new unit)
    ekl_distance_scale: 10.0
    kernel_width_d: 100.0
    # pessimistic pseudo-pair in Q-hat (0: Eq. 22 exactly; see core/policy.py)
    q_prior_weight: 0.01
    ekl: fast
    ekl_azimuth_step_deg: 5.0
    ekl_elevation_step_deg: 5.0
    parzen_bandwidth_deg: 0.0
    n_train_episodes: 50
    # training episodes end at the class certainty (the paper's termination in training; with the entropy reward
    # the same as "terminal", core.training). The stored clutter run (docs/results/clutter/) predates it (t_max)
    train_returns: terminal_shortfall
    t_max: 6
    certainty_threshold: 0.9
    policy: rl
    seed: 0
