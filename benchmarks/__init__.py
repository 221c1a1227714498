"""Benchmarks of the environment (run as modules: ``python -m benchmarks.env_speed``).

Speed is measured by these scripts (``make bench``), not in unit tests: timings depend on
the machine and on what else runs on it, so they are reported side by side with a
reference (CartPole) in one process.
"""
