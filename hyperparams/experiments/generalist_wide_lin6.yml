# docs/generalist.md rows 25-27: masses and stiffnesses randomised over x0.7-1.3 (no lag), the learning rate
# annealed linearly to 0 over 6 M steps, travel weight 2.0 (row 26: --set env_kwargs.reward_weights.travel=2.4,
# row 27: ...=2.2).
# python train.py --conf-file hyperparams/experiments/generalist_wide_lin6.yml --seed 0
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
      travel: 2.0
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
      - 0.7
      - 1.3
      stiffness:
      - 0.7
      - 1.3
      group_size: 2
