# The shipped generalist (agents.load_pretrained()): stock SB3 PPO from scratch (no teacher, no
# cloning), the ppo.yml recipe on observations divided by their own running RMS, with domain
# randomisation of speed, masses and stiffnesses, and a learning rate annealed to 0.
# Shipped: `python train.py --conf-file hyperparams/ppo_generalist.yml --seed 1`, the 6 M-step
# checkpoint. Every value was chosen on validation roads (seeds 2000-2039, the checkpoint on
# 2000-2199); the evidence is docs/generalist.md (each row: benchmarks/generalist.py, the
# checkpoint: experiments/road_sampling.py).
# rl-baselines3-zoo loads the hyperparameter entry unchanged but ignores `project:`, so it
# trains neither on these observations nor with the randomisation.
MRQuarterCar-v0:
  policy: MlpPolicy
  n_timesteps: 6_000_000
  n_envs: 16
  n_steps: 512
  batch_size: 2048
  n_epochs: 10
  learning_rate: lin_3.0e-4  # linear from 3e-4 to 0 over the run
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.0
  normalize: true
  env_kwargs:
    reward_weights: {travel: 2.2}
  env_wrapper:
    - mr_suspension_env.wrappers.DampingMapAction: {cap: 4000.0}

project:
  MRQuarterCar-v0:
    checkpoint_freq: 500_000
    pretrain: {}  # nothing is cloned
    # The network reads the observation divided by its running RMS over the episode
    # (agents.training.sb3.rms_update): with the damping map the policy is homogeneous of degree one,
    # so it acts alike on every ISO 8608 class and speed, and it still sees how large the
    # current motion is against the road's usual one.
    observation: running_rms
    # per episode and per pair of cars: speed, all masses, all stiffnesses (class C: the
    # class does not matter to a homogeneous policy). Heavy cars are drawn more often than
    # light ones: the masses x1.2 cell is the one that binds.
    randomize:
      road_classes: [C]
      speed: [10.0, 30.0]
      mass: [0.8, 1.5]
      stiffness: [0.7, 1.3]
      group_size: 2
