"""Command line: train, evaluate, report and tune MR-damper controllers on MRQuarterCar-v0.

    python train.py                      # = train: PPO into a fresh results/ppo-seed0_N,
                                         #   then its benchmark on validation roads
    python train.py --resume --run-dir DIR   # continue an interrupted run
    python train.py evaluate [--model DIR]   # the benchmark on the evaluation roads
    python train.py baselines            # the eight baselines alone
    python train.py report [--model DIR]
    python train.py tune --trials N [--storage URL]
    python train.py export [--model DIR] --out policy.onnx

Options are never abbreviated, an existing run folder is never written into without
``--resume`` or ``--overwrite``, only ``evaluate`` and ``report`` read the evaluation roads
(:mod:`agents.seeds`), and a mistake ends in one line on stderr with exit status 2
(``python train.py COMMAND --help`` lists every flag with its default).

The logic lives in ``agents``; this file only parses arguments.
"""

from __future__ import annotations

import sys

from agents.cli.main import main

if __name__ == "__main__":
    sys.exit(main())
