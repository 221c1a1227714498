# The shipped preview policy (agents.load_pretrained("preview")): stock SB3 PPO from scratch,
# the generalist's recipe (damping map, observations divided by their running RMS) on class C
# at 20 m/s with the road 4 m ahead of the tire at 16 points in the observation, and the
# env's default reward weights (the share of the gap to the clairvoyant bound is measured in
# that cost). Shipped: the 2.5 M-step checkpoint, chosen on validation roads (seeds
# 2000-2039); README "What preview buys". rl-baselines3-zoo loads the entry but ignores
# `project:` (the running-RMS observation).
MRQuarterCar-v0:
  policy: MlpPolicy
  n_timesteps: 3_000_000
  n_envs: 16
  n_steps: 512
  batch_size: 2048
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [128, 128]
    log_std_init: -1.0
  normalize: true
  env_kwargs:
    reward_weights: {travel: 1.0}
    preview_distance: 4.0
    preview_points: 16
  env_wrapper:
    - mr_suspension_env.wrappers.DampingMapAction: {cap: 4000.0}

project:
  MRQuarterCar-v0:
    checkpoint_freq: 500_000
    pretrain: {}  # nothing is cloned
    observation: running_rms
