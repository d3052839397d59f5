#!/usr/bin/env python3
"""Run hcsynth from a checkout: `python cli.py design examples/paper-hc-p5.yaml`."""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

if __name__ == "__main__":
    try:
        from hcsynth.cli import main  # noqa: E402
    except ImportError as e:  # a Python without hcsynth's dependencies
        print(f"hcsynth: this Python ({sys.executable}) lacks {e.name or e}: run `bash .ci/setup` and use "
              f".venv/bin/hcsynth, or `pip install .` (casadi, numpy, scipy, jinja2, pyyaml, matplotlib)",
              file=sys.stderr)
        sys.exit(2)
    sys.exit(main())
