env_id: MRQuarterCar-v0
algo: ppo
seed: 0
n_timesteps: 4505600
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
randomize:
  road_classes:
  - C
  speed:
  - 10.0
  - 30.0
  mass:
  - 0.8
  - 1.2
  stiffness:
  - 0.8
  - 1.2
  lag:
  - 0.0
  - 0.0
  bouc_wen: 0.0
  group_size: 2
observation: running_rms
pretrain: {}
env_kwargs:
  reward_weights:
    travel: 1.7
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
    - 64
    - 64
    log_std_init: -1.0
