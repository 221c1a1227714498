# SAC from scratch (no warm start). Measured: ~1 400 env steps/s on one core.
MRQuarterCar-v0:
  policy: MlpPolicy
  n_timesteps: 300_000
  n_envs: 8
  learning_rate: 3.0e-4
  buffer_size: 300_000
  batch_size: 256
  gamma: 0.95
  tau: 0.01
  train_freq: 1
  gradient_steps: 2
  learning_starts: 5_000
  ent_coef: auto
  policy_kwargs:
    net_arch: [64, 64]
  normalize: true
  checkpoint_freq: 100_000
  force_map: {cap: 3000.0, exponent: 2.0, mode: force}
