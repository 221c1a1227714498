"""The tools that chose the shipped settings (run as modules from the repository root:
``python -m experiments.road_sampling``). They score on validation roads, below the evaluation
seeds the benchmark reports (:func:`experiments.common.check_seeds`); not installed."""
