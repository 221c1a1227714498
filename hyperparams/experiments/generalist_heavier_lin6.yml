# docs/generalist.md row 29: row 27 (x0.7-1.3 stiffnesses, no lag, lin_3.0e-4 over 6 M, travel weight 2.2) with
# masses randomised over x0.8-1.6: more of the heavy cars, whose cell (masses x1.2) binds every run.
# python train.py --conf-file hyperparams/experiments/generalist_heavier_lin6.yml --seed 0
MRQuarterCar-v0:
  policy: MlpPolicy
  n_timesteps: 6000000
  n_envs: 16
  n_steps: 512
  batch_size: 2048
  n_epochs: 10
  learning_rate: lin_3.0e-4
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
      - 1.6
      stiffness:
      - 0.7
      - 1.3
      group_size: 2
