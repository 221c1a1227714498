# docs/generalist.md row 18: the generalist recipe with a random MR lag (0-20 ms) and travel weight 2.2.
# python train.py --conf-file hyperparams/experiments/generalist_lag_w22.yml --seed 0
MRQuarterCar-v0:
  policy: MlpPolicy
  n_timesteps: 6000000
  n_envs: 16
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
  normalize: true
  env_kwargs:
    reward_weights:
      travel: 2.2
  env_wrapper:
  - mr_suspension_env.wrappers.DampingMapAction:
      cap: 4000.0
project:
  MRQuarterCar-v0:
    checkpoint_freq: 500000
    pretrain: {}
    observation: running_rms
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
      group_size: 2
      lag:
      - 0.0
      - 0.02
