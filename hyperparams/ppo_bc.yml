# rl-baselines3-zoo hyperparameters, keyed by env id (loads in the zoo unchanged). The earlier
# `make run` recipe, kept as an option: behaviour cloning of a clipped-LQR teacher, then PPO
# fine-tuning (`python train.py --conf-file hyperparams/ppo_bc.yml`). The from-scratch recipe
# in hyperparams/ppo.yml replaced it: this one ends within 0.05 % of its teacher (README).
MRQuarterCar-v0:
  policy: MlpPolicy
  n_timesteps: 1_000_000
  n_envs: 32
  n_steps: 512
  batch_size: 4096
  n_epochs: 5
  learning_rate: 3.0e-5
  gamma: 0.95
  gae_lambda: 0.95
  clip_range: 0.1
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -4.0
  normalize: true
  # policy output a in [-1, 1] -> yield force 3000 ((a + 1) / 2)^2 N
  env_wrapper:
    - mr_suspension_env.wrappers.ForceMapAction: {cap: 3000.0, exponent: 2.0}

# train.py's own settings, which rl-baselines3-zoo never reads (it reads only the entry of the
# env it trains). A zoo run therefore trains the same PPO without the warm start.
project:
  MRQuarterCar-v0:
    # a checkpoint every this many env steps (and at least every few minutes, and at the end)
    checkpoint_freq: 200_000
    # behaviour-cloning warm start (agents.training.cloning.behaviour_clone). The teacher's gains were
    # chosen on validation roads (seeds 2000-2039, never the evaluation seeds 10000+): among
    # the clipped-LQR weights within 0.1 % of the best mean return, the one that
    # Pareto-dominates sky-hook with the largest smallest margin (README, "How the shipped
    # policy was made").
    pretrain:
      teacher: clipped_lqr
      teacher_kwargs: {q_body_acc: 1.0, q_tire_load: 1.0, q_susp_defl: 3.0, r_force: 3.0}
      samples: 320_000
      epochs: 15
      critic_warmup: 100_000
