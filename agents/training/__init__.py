"""Training with Stable-Baselines3: run configurations (:mod:`~agents.training.config`), the
algorithm registry (:mod:`~agents.training.algorithms`), the SB3 vector env
(:mod:`~agents.training.sb3`), what a policy reads (:mod:`~agents.training.policy`), run folders
and loading (:mod:`~agents.training.runs`), callbacks, learning curves and progress, the training
loop (:mod:`~agents.training.trainer`), seed runs and tuning. Submodules are imported where used:
this package's own import loads nothing heavy."""
