# The shipped generalist (agents.load_pretrained()): stock SB3 PPO from scratch, as in ppo.yml,
# on scale-free observations and with domain randomisation. rl-baselines3-zoo loads the
# hyperparameter entry unchanged (it ignores `project:`, so the zoo trains without the
# randomisation). Every value was chosen on validation roads (seeds 2000-2039); the evidence is
# docs/generalist.md, each row reproducible with benchmarks/generalist.py.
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
    net_arch: [64, 64]
    log_std_init: -1.0
  normalize: true
  env_kwargs:
    reward_weights: {travel: 1.7}
  # damping map (Fy = c |x2' - x1'|) on scale-free observations (the observation divided by
  # its own size): the policy is homogeneous of degree one, so it acts alike on every ISO
  # 8608 class; the class need not be randomised
  env_wrapper:
    - mr_suspension_env.wrappers.DampingMapAction: {cap: 4000.0}
    - mr_suspension_env.wrappers.ScaleFreeObservation

project:
  MRQuarterCar-v0:
    checkpoint_freq: 500_000
    pretrain: {}  # nothing is cloned
    # per episode and per pair of cars: speed, masses, stiffnesses, the damper's response
    # lag, and the Bouc-Wen damper in a quarter of the episodes
    randomize:
      road_classes: [C]
      speed: [10.0, 30.0]
      mass: [0.8, 1.2]
      stiffness: [0.8, 1.2]
      lag: [0.0, 0.02]
      bouc_wen: 0.25
      group_size: 2
