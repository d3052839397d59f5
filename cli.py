#!/usr/bin/env python3
"""Run hcsynth from a checkout: `python cli.py design examples/paper-hc-p5.yaml`."""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from hcsynth.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
