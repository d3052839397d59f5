"""Relaxation tests as data: CSV in (columns t,x,F [s, m, N]) and out; the contact point
and the protocol's phases found in the data (docs/method.md, "Identification")."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from ..errors import SpecError

MIN_SAMPLES = 40
ONSET_SIGMAS = 5.0  # contact: the force above the offset by this many noise deviations ...
ONSET_FLOOR = 0.01  # ... and by at least this share of the force's range
ONSET_RUN = 3  # ... for this many samples in a row
HOLD_TOLERANCE = 0.005  # the hold: indentation within this share of its maximum
MAX_SAMPLES = 200_000  # samples of one test: the fits' time grows with it
UNIT_CHECK_DEPTH_M = 0.1  # a relaxation test deeper than this was likely not recorded in metres (a warning)
PLAUSIBLE_FORCE_N = (1e-3, 1e3)  # a peak force outside this is likely not in newtons
DT_RANGE_S = (1e-6, 10.0)  # median time step of a test (refused outside)
X_LIMIT_M, F_LIMIT_N, X_MIN_M = 1e3, 1e9, 1e-9  # refused beyond: no relaxation test is there


@dataclass(frozen=True)
class Relaxation:
    """A test: ``x`` is the indentation from the detected surface (``surface_m``, the position
    at the last sample before the force rose above its noise; 0 when the test starts in
    contact), ``F`` the force with the offset removed. ``start`` is the first sample in
    contact; ``phases`` name slices of the samples from ``start`` on. A force that stiffens
    rises out of the noise after the true contact: the fits place the surface themselves
    between ``approach`` (the indenter at rest) and ``start``."""

    t: np.ndarray
    x: np.ndarray
    F: np.ndarray  # offset removed
    offset: float
    start: int  # first sample in contact
    source: str
    noise_std: float = 0.0  # of the force before contact [N] (0: no samples before contact)
    surface_m: float = 0.0  # the machine position of the tissue surface [m]
    phases: dict = None  # name -> (first, stop) indices of the whole test: ramp, hold, unload
    warnings: tuple = ()
    approach: int | None = None  # the last sample at rest before the indenter moved (None: in contact)

    @property
    def contact_time_s(self) -> float:
        return float(self.t[self.start])

    def phase_mask(self, name: str) -> np.ndarray:
        """Samples of the whole test in phase ``name``."""
        a, b = self.phases[name]
        m = np.zeros(len(self.t), dtype=bool)
        m[a:b] = True
        return m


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
    samples = sum(1 for ln in lines[1:] if ln.strip())
    if samples > MAX_SAMPLES:
        raise SpecError(src, "<file>", f"{samples} samples", f"at most {MAX_SAMPLES} (the paper's protocol at 1 kHz has "
                        f"about 21500; a fit of every law on 200000 takes about a minute): resample the test")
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
    return relaxation(t, x, F, src)


def relaxation(t: np.ndarray, x: np.ndarray, F: np.ndarray, src: str = "<data>") -> Relaxation:
    """Find the contact, the offset, the noise and the phases of a test (t, x, F)."""
    dt = float(np.median(np.diff(t)))
    if not (np.all(np.isfinite(np.diff(t))) and DT_RANGE_S[0] <= dt <= DT_RANGE_S[1]):
        raise SpecError(src, "t", f"a median time step of {dt:.3g} s",
                        f"time steps from {DT_RANGE_S[0]:g} to {DT_RANGE_S[1]:g} s (t in seconds)")
    for name, v, top in (("x", x, X_LIMIT_M), ("F", F, F_LIMIT_N)):
        big = float(np.max(np.abs(v)))
        if not big <= top:
            raise SpecError(src, name, f"values up to {big:.3g}", f"|{name}| <= {top:g} "
                            f"({'m' if name == 'x' else 'N'}): no relaxation test reaches beyond")
    xmax = float(np.max(x))
    if not xmax > X_MIN_M:
        raise SpecError(src, "x", "no positive indentation" if not xmax > 0 else f"a deepest x of {xmax:.3g} m",
                        f"a test that indents the tissue (x above {X_MIN_M:g} m)")
    moving = int(np.nonzero(x > 1e-3 * xmax)[0][0])
    if moving == 0:  # the test starts in contact (the paper's protocol): no offset to remove
        start, offset, noise, surface, approach = 0, 0.0, 0.0, 0.0, None
    else:
        start, offset, noise = _onset(F, moving, src)
        surface = float(x[start - 1])
        approach = min(moving, start) - 1
    Fc = F - offset
    if len(t) - start < MIN_SAMPLES:
        raise SpecError(src, "<samples>", f"{len(t) - start} samples in contact", f"at least {MIN_SAMPLES}")
    xi = x - surface
    phases = _phases(xi, start)
    warn = []
    depth, peak = float(np.max(xi[start:])), float(np.max(Fc[start:]))
    if depth > UNIT_CHECK_DEPTH_M:
        warn.append(f"{src}: the indentation reaches {depth:.4g} m, implausible for soft tissue: x must be in "
                    f"metres (was it written in mm?)")
    if not PLAUSIBLE_FORCE_N[0] <= peak <= PLAUSIBLE_FORCE_N[1]:
        warn.append(f"{src}: the force peaks at {peak:.4g} N above the offset, outside the plausible "
                    f"{PLAUSIBLE_FORCE_N[0]:g}-{PLAUSIBLE_FORCE_N[1]:g} N: F must be in newtons")
    return Relaxation(t=t, x=xi, F=Fc, offset=offset, start=start, source=src, noise_std=noise,
                      surface_m=surface, phases=phases, warnings=tuple(warn), approach=approach)


def _onset(F: np.ndarray, moving: int, src: str) -> tuple[int, float, float]:
    """The first contact sample, the force offset and its noise: the force before the
    indenter moves gives a first offset and noise; contact is where the force rises above
    them (ONSET_SIGMAS deviations, at least ONSET_FLOOR of the range) for ONSET_RUN samples,
    walked back to the last sample still within two deviations; offset and noise are then
    re-estimated from every sample before contact (the approach in air included)."""
    offset, noise = _level(F[:moving])
    thr = offset + max(ONSET_SIGMAS * noise, ONSET_FLOOR * (float(np.max(F)) - offset))
    above = F > thr
    run = np.ones(len(F) - ONSET_RUN + 1, dtype=bool) if len(F) >= ONSET_RUN else np.zeros(0, dtype=bool)
    for j in range(ONSET_RUN):
        run &= above[j:len(F) - ONSET_RUN + 1 + j]
    hits = np.nonzero(run[moving:])[0]
    if not len(hits):
        raise SpecError(src, "F", f"no force rising above the offset {offset:.4g} N (noise {noise:.3g} N) while "
                                  f"indenting", "a test with contact")
    c = moving + int(hits[0])
    while c > 1 and F[c - 1] > offset + 2.0 * noise:
        c -= 1
    offset, noise = _level(F[:c])
    return c, offset, noise


def _level(v: np.ndarray) -> tuple[float, float]:
    """Median and a robust standard deviation (1.4826 MAD) of a force level."""
    med = float(np.median(v))
    return med, 1.4826 * float(np.median(np.abs(v - med)))


def _phases(x: np.ndarray, start: int) -> dict:
    """Ramp (contact to the hold), hold (the longest run within HOLD_TOLERANCE of the deepest
    indentation) and unload (after the hold), as (first, stop) indices; a phase the test lacks
    is empty (first == stop)."""
    xs = x[start:]
    deep = xs >= float(np.max(xs)) * (1.0 - HOLD_TOLERANCE)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], deep.astype(np.int8), [0]])))
    runs = list(zip(edges[::2], edges[1::2]))
    a, b = max(runs, key=lambda r: r[1] - r[0])
    n = len(x)
    return {"ramp": (start, start + int(a)), "hold": (start + int(a), start + int(b)), "unload": (start + int(b), n)}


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
