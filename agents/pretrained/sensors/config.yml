env_id: MRQuarterCar-v0
algo: ppo
seed: 0
n_timesteps: 1500000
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
keep_best: false
best_by: return
randomize:
  road_classes:
  - C
  speed:
  - 10.0
  - 30.0
  mass:
  - 0.8
  - 1.5
  stiffness:
  - 0.7
  - 1.3
  group_size: 2
observation: running_rms
pretrain: {}
init_from: agents/pretrained/generalist
estimator: kalman
env_kwargs:
  reward_weights:
    travel: 1.25
  observation: sensors
algo_kwargs:
  policy: MlpPolicy
  n_steps: 512
  batch_size: 2048
  n_epochs: 10
  learning_rate: lin_1.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch:
    - 64
    - 64
    log_std_init: -1.0
