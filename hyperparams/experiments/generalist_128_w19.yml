# docs/generalist.md rows 19-20: the generalist recipe with a [128, 128] network and travel weight 1.9
# (stopped at 5 M steps). python train.py --conf-file hyperparams/experiments/generalist_128_w19.yml --seed 0
MRQuarterCar-v0:
  policy: MlpPolicy
  n_timesteps: 8000000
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
    - 128
    - 128
    log_std_init: -1.0
  normalize: true
  env_kwargs:
    reward_weights:
      travel: 1.9
  env_wrapper:
  - mr_suspension_env.wrappers.DampingMapAction:
      cap: 4000.0
project:
  MRQuarterCar-v0:
    checkpoint_freq: 1000000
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
