# rl-baselines3-zoo hyperparameters (loads in the zoo unchanged; see ppo.yml for the command).
# SAC from scratch (no warm start): the shipped policy (`python train.py --algo sac`, ~18 min on
# 2 cores, ~1 400 env steps/s). Validation return by budget (seeds 2000-2039, 40 roads):
# 300 k -5645, 600 k -5662, 900 k -5605, 1.2 M -5554, 1.5 M -5552 (clipped LQR -5651).
MRQuarterCar-v0:
  policy: MlpPolicy
  n_timesteps: 1_500_000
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
  # policy output a in [-1, 1] -> yield force 3000 ((a + 1) / 2)^2 N
  env_wrapper:
    - mr_suspension_env.wrappers.ForceMapAction: {cap: 3000.0, exponent: 2.0}

# train.py's own settings (rl-baselines3-zoo never reads them).
project:
  MRQuarterCar-v0:
    checkpoint_freq: 300_000
