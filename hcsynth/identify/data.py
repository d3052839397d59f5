"""Relaxation tests as data: CSV in (columns t,x,F [s, m, N]) and out."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from ..errors import SpecError

MIN_SAMPLES = 40


@dataclass(frozen=True)
class Relaxation:
    t: np.ndarray
    x: np.ndarray
    F: np.ndarray  # offset removed
    offset: float
    start: int  # first sample in contact
    source: str


def load_csv(path: str) -> Relaxation:
    """Read and check a relaxation test; bad data raises SpecError naming what and where."""
    src = str(path)
    try:
        with open(src, encoding="utf-8") as f:
            lines = f.read().splitlines()
    except FileNotFoundError:
        raise SpecError(src, "<file>", "no such file", "a CSV file with columns t,x,F") from None
    except (OSError, UnicodeDecodeError) as e:
        raise SpecError(src, "<file>", f"unreadable ({e.__class__.__name__})", "a UTF-8 CSV file") from None
    if lines and lines[0].startswith("\ufeff"):  # a UTF-8 byte-order mark (spreadsheet exports)
        lines[0] = lines[0][1:]
    lines = [ln for ln in lines if ln.strip()]
    if not lines:
        raise SpecError(src, "<file>", "an empty file", "a header row t,x,F and samples")
    head = [h.strip() for h in lines[0].split(",")]
    missing = [c for c in ("t", "x", "F") if c not in head]
    if missing:
        raise SpecError(src, "header", f"columns {head}", f"a header naming t, x and F (missing {', '.join(missing)})")
    idx = [head.index(c) for c in ("t", "x", "F")]
    rows = []
    for n, ln in enumerate(lines[1:], start=2):
        cells = ln.split(",")
        if len(cells) != len(head):
            raise SpecError(src, f"line {n}", f"{len(cells)} cells", f"{len(head)} cells, as in the header")
        try:
            vals = [_number(cells[i]) for i in idx]
        except ValueError:
            bad = next(cells[i] for i in idx if not _isfloat(cells[i]))
            raise SpecError(src, f"line {n}", f"a non-numeric cell {bad.strip()!r}", "numbers") from None
        if not all(math.isfinite(v) for v in vals):
            raise SpecError(src, f"line {n}", "NaN or infinity", "finite numbers")
        rows.append(vals)
    if len(rows) < MIN_SAMPLES:
        raise SpecError(src, "<samples>", f"{len(rows)} samples", f"at least {MIN_SAMPLES}")
    a = np.array(rows)
    t, x, F = a[:, 0], a[:, 1], a[:, 2]
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.nonzero(dt <= 0)[0][0])
        raise SpecError(src, f"line {k + 3}", f"t = {t[k + 1]!r} after {t[k]!r}", "strictly increasing time")
    xmax = float(np.max(x))
    if not xmax > 0:
        raise SpecError(src, "x", "no positive indentation", "a test that indents the tissue (x > 0)")
    inside = np.nonzero(x > 1e-3 * xmax)[0]
    start = int(inside[0])
    offset = float(np.median(F[:start])) if start > 0 else 0.0
    Fc = F - offset
    if not np.max(Fc[start:]) > 0:
        raise SpecError(src, "F", "no force above the offset while indenting", "a test with contact")
    if len(t) - start < MIN_SAMPLES:
        raise SpecError(src, "<samples>", f"{len(t) - start} samples in contact", f"at least {MIN_SAMPLES}")
    return Relaxation(t=t, x=x, F=Fc, offset=offset, start=start, source=src)


_NUMBER = re.compile(r"^\s*[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?\s*$")


def _number(s: str) -> float:
    """A CSV cell as a number: plain decimal notation only (Python's float() would read
    '1_0' as 10 and 'nan' or 'inf' as numbers)."""
    if not _NUMBER.match(s):
        raise ValueError(s)
    return float(s)


def _isfloat(s: str) -> bool:
    return bool(_NUMBER.match(s))


def csv_text(t, x, F) -> str:
    rows = ["t,x,F"] + [f"{a:.6f},{b:.9e},{c:.9g}" for a, b, c in zip(t, x, F)]
    return "\n".join(rows) + "\n"
