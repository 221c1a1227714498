env_id: MRQuarterCar-v0
algo: sac
seed: 0
n_timesteps: 1500000
n_envs: 8
normalize: true
force_map:
  cap: 3000.0
  exponent: 2.0
  mode: force
checkpoint_freq: 300000
randomize: false
pretrain: {}
env_kwargs: {}
algo_kwargs:
  policy: MlpPolicy
  learning_rate: 0.0003
  buffer_size: 300000
  batch_size: 256
  gamma: 0.95
  tau: 0.01
  train_freq: 1
  gradient_steps: 2
  learning_starts: 5000
  ent_coef: auto
  policy_kwargs:
    net_arch:
    - 64
    - 64
