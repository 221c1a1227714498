# PPO from scratch (no teacher, no behaviour cloning, no pretraining) on MRQuarterCar-v0.
# rl-baselines3-zoo style: hyperparameters keyed by env id; every key of hyperparams/ppo.yml is
# set here so that nothing is inherited from it (``pretrain: {}`` = nothing is cloned).
# Every value was chosen on validation roads (seeds 2000-2039), never on the evaluation seeds;
# the evidence: docs/ppo_from_scratch.md, reproducible with benchmarks/ppo_sweep.py.
# Project-only (non-zoo) keys: force_map, checkpoint_freq, pretrain.
MRQuarterCar-v0:
  policy: MlpPolicy
  n_timesteps: 3_000_000
  n_envs: 16
  n_steps: 512
  batch_size: 2048
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.0
  normalize: true
  # Training reward only: suspension travel weighted 1.7 (default 1). The benchmark and every
  # validation score use the env's default weights (1/1/1). With 1.0 PPO lands on the
  # comfortable, long-travel side of sky-hook (travel +2.4 %); 1.7 is where all validation
  # seeds tried land better than sky-hook on all three metrics.
  env_kwargs:
    reward_weights: {travel: 1.7}
  checkpoint_freq: 500_000
  # policy output a in [-1, 1] -> damping c = 4000 (a + 1) / 2 N s/m, Fy = c |x2' - x1'|
  # (agents.sb3.YieldForceMap): exploration noise scales with the motion
  force_map: {cap: 4000.0, exponent: 1.0, mode: damping}
  pretrain: {}
