# The shipped sensor policy (agents.load_pretrained("sensors")): the shipped generalist
# fine-tuned on what a control unit can know. It trains on the production sensors
# (observation: sensors, the defaults of mr_suspension_env.sensors.Sensors) through the Kalman
# filter of agents.controllers.estimators (the network and the damping map read its estimate of the
# state; the policy runs behind agents.controllers.estimators.Estimated), starting from the generalist's
# network, optimiser and VecNormalize statistics (init_from), with the learning rate falling
# linearly from 1e-4 and a training travel weight of 1.25 (the generalist trained with 2.2).
# Shipped: `python train.py --conf-file hyperparams/ppo_sensors.yml`, seed 0, its checkpoint
# at 1 007 616 steps (checkpoints/model_1007616_steps.zip with its VecNormalize statistics).
# The travel weight and the checkpoint were chosen on validation roads (seeds 2000-2019,
# python -m experiments.sensor_candidates): the 0.5, 1.0 and 1.5 M-step models of this run
# and of one with weight 1.0 (seed 1) against the Kalman sky-hook in the 11 robustness cells
# on the default sensors and on sensors twice as noisy and late; this one has the largest
# smallest margin over the 66 cell metrics (docs/sensors.md). The recipe trained from scratch
# is hyperparams/experiments/sensors_scratch.yml.
MRQuarterCar-v0:
  policy: MlpPolicy
  n_timesteps: 1_500_000
  n_envs: 16
  n_steps: 512
  batch_size: 2048
  n_epochs: 10
  learning_rate: lin_1.0e-4  # linear from 1e-4 to 0 over the run
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs:
    net_arch: [64, 64]
    log_std_init: -1.0
  normalize: true
  env_kwargs:
    reward_weights: {travel: 1.25}
    observation: sensors
  env_wrapper:
    - mr_suspension_env.wrappers.DampingMapAction: {cap: 4000.0}

project:
  MRQuarterCar-v0:
    checkpoint_freq: 500_000
    pretrain: {}  # nothing is cloned
    init_from: agents/pretrained/generalist
    # The network reads the observation divided by its running RMS over the episode
    # (agents.training.sb3.rms_update), as the generalist's does.
    observation: running_rms
    estimator: kalman
    # per episode and per pair of cars: speed, all masses, all stiffnesses (the generalist's
    # training ranges for the car; class C: the class does not matter to a homogeneous policy)
    randomize:
      road_classes: [C]
      speed: [10.0, 30.0]
      mass: [0.8, 1.5]
      stiffness: [0.7, 1.3]
      group_size: 2
