# Feasibility check for the lag cell: can any PPO policy, trained on the nominal car with a
# fixed 15 ms MR lag, be no worse than sky-hook with the same lag on all three metrics?
# The generalist's recipe (running RMS, damping map, lin_3.0e-4) on one car and one damper.
# python train.py --conf-file hyperparams/experiments/lag15_specialist.yml --seed 0 \
#     --set env_kwargs.reward_weights.travel=3.0
MRQuarterCar-v0:
  policy: MlpPolicy
  n_timesteps: 3_000_000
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
    pretrain: {}
    observation: running_rms
    randomize:
      road_classes: [C]
      speed: [10.0, 30.0]
      mass: [1.0, 1.0]
      stiffness: [1.0, 1.0]
      lag: [0.015, 0.015]
      group_size: 2
