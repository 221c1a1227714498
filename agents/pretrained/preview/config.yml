env_id: MRQuarterCar-v0
algo: ppo
seed: 0
n_timesteps: 2506752
n_envs: 16
normalize: true
force_map:
  cap: 4000.0
  exponent: 1.0
  mode: damping
checkpoint_freq: 500000
checkpoint_seconds: 120.0
eval_freq: 500000
eval_roads: 4
randomize: false
observation: running_rms
pretrain: {}
env_kwargs:
  reward_weights:
    travel: 1.0
  preview_distance: 4.0
  preview_points: 16
algo_kwargs:
  policy: MlpPolicy
  n_steps: 512
  batch_size: 2048
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch:
    - 128
    - 128
    log_std_init: -1.0
