"""The command line ``train.py`` (:mod:`~agents.cli.main`, its parser :mod:`~agents.cli.args`)
and the install step that compiles the physics kernels (``python -m agents.cli.warmup``)."""
