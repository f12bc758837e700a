# A scenario on a recorded view set: photographs with known poses instead of meshes (core.view_sets,
# docs/your-objects.md "I have photographs, not meshes"). The classes and poses come from the view set; no object
# set, mesh or renderer is used. view_set: a COIL-layout folder (obj<N>__<angle>.png, e.g. COIL-100's 72 views
# 5 degrees apart) or a manifest (.csv / .yaml); a relative path is relative to this file, so give yours with
#   experiment --scenario avr_nodes/config/view_sets/coil.yaml --set view_set=/path/to/coil-100
# Model views: the views on the 10-degree grid (every other COIL view); the training and evaluation episodes run
# on the other views (the paper's protocol, section 6.3), each image the recorded view nearest to the executed
# pose (up to 5 degrees off it with COIL's spacing). The other settings are the cups scenario's, at 32x32 pixels.
# view_set_uses (left out here: all three) selects what the view set serves: [model, training, evaluation];
# a use left out renders the object set, whose classes must then be the view set's (docs/your-objects.md).
/**:
  ros__parameters:
    view_set: coil-100
    dims: 1
    image_width: 32
    image_height: 32
    fov_deg: 30.0
    fixed_elevation_deg: 20.0
    model_azimuth_step_deg: 10.0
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
    # D in tenths of a nat of the EKL (ekl_distance_scale: 10; cups.yaml, docs/policy.md): D = 30 is the D = 3
    # nats shipped before the unit changed (the same kernel)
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
    # training episodes end at the class certainty (the paper's termination in training; core.training). The
    # stored view-set runs (docs/results/view_sets/) predate it (t_max)
    train_returns: terminal_shortfall
    t_max: 8
    certainty_threshold: 0.9
    policy: rl
    seed: 0
