env_id: MRQuarterCar-v0
algo: ppo
seed: 0
n_timesteps: 1000000
n_envs: 32
normalize: true
force_map:
  cap: 3000.0
  exponent: 2.0
  mode: force
checkpoint_freq: 200000
randomize: false
pretrain:
  teacher: clipped_lqr
  teacher_kwargs:
    q_body_acc: 1.0
    q_tire_load: 1.0
    q_susp_defl: 3.0
    r_force: 3.0
  samples: 320000
  epochs: 15
  critic_warmup: 100000
env_kwargs: {}
algo_kwargs:
  policy: MlpPolicy
  n_steps: 512
  batch_size: 4096
  n_epochs: 5
  learning_rate: 3.0e-05
  gamma: 0.95
  gae_lambda: 0.95
  clip_range: 0.1
  ent_coef: 0.0
  policy_kwargs:
    net_arch:
    - 64
    - 64
    log_std_init: -4.0
