"""The closed-loop metrics (docs/method.md, "Simulation and metrics"), defined once.

:class:`Metrics` accumulates them over blocks of samples for any number of closed loops
at once: a whole trajectory is one block of one loop, a batch adds one sample of every
loop at a time (memory O(batch) whatever the duration). Mean and standard deviation
are merged blockwise (Chan et al.), so one block gives the two-pass values.

- rise time: from the first sample at or past 10 % of the step to the first at or past
  90 % (both after the step time; NaN / None when not reached);
- overshoot [N]: how far the force goes past the final reference after the step (>= 0);
- MFE [N]: mean |F - r|; STD [N]: standard deviation of F - r; peak [N]: max F;
- final error [N]: F - r at the last sample;
- hold error [N]: rms and max |F - r| from 2 s after the step to the end (NaN / None when
  the run ends before).
"""

from __future__ import annotations

import numpy as np

HOLD_AFTER_S = 2.0  # the hold window starts this long after the step of the reference


class Metrics:
    """Accumulate the metrics of ``batch`` closed loops stepping from ``reference.initial`` to
    ``final`` (default ``reference.final``; an array gives each loop its own) at
    ``reference.step_time``."""

    def __init__(self, reference, batch: int = 1, final=None):
        self.ref = reference
        lo = reference.initial
        hi = np.broadcast_to(np.asarray(reference.final if final is None else final, dtype=float), (batch,))
        self.hi = hi
        self.up = hi >= lo
        self.l10, self.l90 = lo + 0.1 * (hi - lo), lo + 0.9 * (hi - lo)
        self.count = 0
        self.mean = np.zeros(batch)
        self.m2 = np.zeros(batch)
        self.abs_sum = np.zeros(batch)
        self.peak = np.full(batch, -np.inf)
        self.extreme = np.full(batch, -np.inf)  # max F (step up) or -min F (step down) after the step
        self.t10 = np.full(batch, np.nan)
        self.t90 = np.full(batch, np.nan)
        self.last = np.zeros(batch)
        self.hold_count = 0  # samples in the hold window (from step_time + HOLD_AFTER_S)
        self.hold_sq = np.zeros(batch)
        self.hold_max = np.zeros(batch)

    def add(self, t, F, r) -> None:
        """Samples at times ``t`` (T,): forces ``F`` (T, batch) against references ``r`` (T,)
        (a diverged loop's inf and NaN give NaN metrics, without numpy's warnings)."""
        with np.errstate(over="ignore", invalid="ignore"):
            self._add(t, F, r)

    def _add(self, t, F, r) -> None:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        F = np.asarray(F, dtype=float).reshape(len(t), -1)
        r = np.asarray(r, dtype=float).reshape(len(t), -1)
        err = F - r
        nb = len(t)
        mean_b = err.mean(axis=0)
        m2_b = ((err - mean_b) ** 2).sum(axis=0)
        n = self.count + nb
        delta = mean_b - self.mean
        self.m2 = self.m2 + m2_b + delta * delta * (self.count * nb / n)
        self.mean = self.mean + delta * (nb / n)
        self.count = n
        self.abs_sum = self.abs_sum + np.abs(err).sum(axis=0)
        np.maximum(self.peak, F.max(axis=0), out=self.peak)
        after = t >= self.ref.step_time
        if after.any():
            Fa, ta = F[after], t[after]
            np.maximum(self.extreme, np.where(self.up, Fa, -Fa).max(axis=0), out=self.extreme)
            for level, first in ((self.l10, self.t10), (self.l90, self.t90)):
                pending = np.isnan(first)
                if pending.any():
                    hit = np.where(self.up, Fa >= level, Fa <= level)
                    found = pending & hit.any(axis=0)
                    first[found] = ta[np.argmax(hit[:, found], axis=0)]
        self.last = err[-1]
        hold = t >= self.ref.step_time + HOLD_AFTER_S
        if hold.any():
            eh = err[hold]
            self.hold_count += int(hold.sum())
            self.hold_sq = self.hold_sq + (eh * eh).sum(axis=0)
            np.maximum(self.hold_max, np.abs(eh).max(axis=0), out=self.hold_max)

    def result(self) -> dict:
        """{key: array (batch,)}: rise_time_s, overshoot_n, mfe_n, std_n, peak_n, final_error_n,
        hold_rms_error_n, hold_max_error_n."""
        hi = self.hi
        over = np.where(self.up, self.extreme - hi, self.extreme + hi)
        return {
            "rise_time_s": self.t90 - self.t10,
            "overshoot_n": np.maximum(0.0, over),
            "mfe_n": self.abs_sum / self.count,
            "std_n": np.sqrt(self.m2 / self.count),
            "peak_n": self.peak.copy(),
            "final_error_n": self.last.copy(),
            # rms and max |F - r| from step_time + HOLD_AFTER_S to the end (NaN: the run ends before)
            "hold_rms_error_n": (np.sqrt(self.hold_sq / self.hold_count) if self.hold_count
                                 else np.full(len(self.hi), np.nan)),
            "hold_max_error_n": self.hold_max.copy() if self.hold_count else np.full(len(self.hi), np.nan),
        }


def metrics(tr, reference) -> dict:
    """The metrics of one trajectory (``tr.t``, ``tr.F``, ``tr.r``) as plain floats; a rise
    time not reached and a hold error of a run that ends before the hold are None."""
    acc = Metrics(reference)
    acc.add(tr.t, tr.F[:, None], tr.r)
    out = {k: float(v[0]) for k, v in acc.result().items()}
    if not np.isfinite(out["rise_time_s"]):
        out["rise_time_s"] = None
    for k in ("hold_rms_error_n", "hold_max_error_n"):
        if not np.isfinite(out[k]):
            out[k] = None
    return out
