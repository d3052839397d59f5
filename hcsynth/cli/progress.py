"""Progress lines on stderr for work that takes more than a moment.

On only when stderr is a terminal and --quiet was not given, so pipes, logs and
CI stay clean.
"""

from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, quiet: bool = False, stream=None):
        self.stream = stream or sys.stderr
        self.enabled = not quiet and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t0 = time.monotonic()

    def __call__(self, message: str) -> None:
        if self.enabled:
            print(f"[{time.monotonic() - self.t0:6.1f} s] {message}", file=self.stream, flush=True)
