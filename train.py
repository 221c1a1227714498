"""Command line: train, evaluate, report and tune MR-damper controllers on MRQuarterCar-v0.

    python train.py                      # = train: PPO, then the standard benchmark
    python train.py --resume --run-dir DIR   # continue an interrupted run
    python train.py evaluate [--model DIR]
    python train.py report [--model DIR]
    python train.py tune --trials N [--storage URL]
    python train.py export [--model DIR] --out policy.onnx

Options are never abbreviated, an existing run folder is never written into without
``--resume`` or ``--overwrite``, and a mistake ends in one line on stderr with exit status 2
(``python train.py COMMAND --help`` lists every flag with its default).

The logic lives in ``agents``; this file only parses arguments.
"""

from __future__ import annotations

import sys

from agents.cli import main

if __name__ == "__main__":
    sys.exit(main())
