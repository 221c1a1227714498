# rl-baselines3-zoo hyperparameters, keyed by env id: this file loads in the zoo unchanged
#   python -m rl_zoo3.train --algo ppo --env MRQuarterCar-v0 --gym-packages mr_suspension_env \
#       --conf-file hyperparams/ppo.yml --num-threads 1
# and `python train.py` (= `make run`) reads the same entry. PPO from scratch: no teacher, no
# behaviour cloning, no pretraining of any kind. Every value was chosen on validation roads
# (seeds 2000-2099), never on the evaluation seeds; the evidence is docs/ppo_from_scratch.md
# (python train.py seeds --validation ...). The resolved config is saved beside every
# model train.py trains (results/<run>/config.yml).
MRQuarterCar-v0:
  policy: MlpPolicy
  n_timesteps: 3_000_000
  # 256 cars x 32 steps per rollout (8192 transitions, as 64 x 128 before): a quarter of
  # SB3's per-step overhead per transition, the same gradient steps (minibatch 1024, 5 epochs)
  n_envs: 256
  n_steps: 32
  batch_size: 1024
  n_epochs: 5
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.0
    # torch's one-kernel Adam: the same update in fewer operations
    optimizer_kwargs: {fused: true}
  normalize: true
  # Training reward only: suspension travel weighted 2.2 (default 1). The benchmark and every
  # validation score use the env's default weights (1/1/1). PPO lands on a ridge between
  # comfort and travel; 2.2 puts the ten seeds' landing points on the dominating side of
  # sky-hook on 100 validation roads (9 of 10; 1.7 gave 7 of 10).
  env_kwargs:
    reward_weights: {travel: 2.2}
  # policy output a in [-1, 1] -> damping c = 4000 (a + 1) / 2 N s/m, Fy = c |x2' - x1'|:
  # exploration noise scales with the motion
  env_wrapper:
    - mr_suspension_env.wrappers.DampingMapAction: {cap: 4000.0}

# train.py's own settings, which rl-baselines3-zoo never reads.
project:
  MRQuarterCar-v0:
    checkpoint_freq: 250_000
    eval_roads: 50  # the learning curve on 50 validation roads (20 chose too noisily)
    # scored by a second process on the core the one-thread learner leaves idle: the same
    # rows, and 13 s less training wall time
    eval_in_background: true
    # keep the policy of the best evaluation in best/, as SB3's EvalCallback keeps its best
    # model; make run benchmarks that one. best_by margin: the evaluation furthest inside the
    # region where it beats sky-hook on all three metrics and every baseline's return (the
    # largest of the smallest of those four margins), chosen over the highest return on
    # validation roads 2100-2199 (docs/ppo_from_scratch.md)
    keep_best: true
    best_by: margin
    pretrain: {}  # nothing is cloned
