"""Command line: train, evaluate, report and tune MR-damper controllers on MRQuarterCar-v0.

    python train.py                      # = train: PPO, then the standard benchmark
    python train.py evaluate [--model DIR]
    python train.py report [--model DIR]
    python train.py tune --trials N [--storage URL]

The logic lives in ``agents``; this file only parses arguments.
"""

from __future__ import annotations

import sys

from agents.cli import main

if __name__ == "__main__":
    sys.exit(main())
