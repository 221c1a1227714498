# The earlier sensor policy (shipped before the fine-tuned one of hyperparams/ppo_sensors.yml):
# the generalist's recipe (ppo_generalist.yml) trained from scratch on what a control unit can
# know: the production sensors (observation: sensors, the defaults of
# mr_suspension_env.sensors.Sensors), through the Kalman filter of agents.controllers.estimators (the
# network and the damping map read its estimate of the state; the policy runs behind
# agents.controllers.estimators.Estimated), with a training travel weight of 2.6 instead of 2.2:
# `python train.py --conf-file hyperparams/experiments/sensors_scratch.yml --seed 1`, the
# 6 M-step model. The travel weight was chosen on validation roads (seeds 2000-2019) among
# 2.2, 2.6 and 3.0 and their 4.5-6 M-step checkpoints; none was no worse than the Kalman
# sky-hook in every cell (docs/sensors.md).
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
    reward_weights: {travel: 2.6}
    observation: sensors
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
    estimator: kalman
    # per episode and per pair of cars: speed, all masses, all stiffnesses (class C: the
    # class does not matter to a homogeneous policy). Heavy cars are drawn more often than
    # light ones: the masses x1.2 cell is the one that binds.
    randomize:
      road_classes: [C]
      speed: [10.0, 30.0]
      mass: [0.8, 1.5]
      stiffness: [0.7, 1.3]
      group_size: 2
