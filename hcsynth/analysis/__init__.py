"""The analysis of a lowered controller: what it is at a frozen scheduling variable and its
margins over the force range (:mod:`.schedule`), the true loop of a simulation or of a drawn
sample (:mod:`.true_loop`), and the safety verdicts of a closed-loop run (:mod:`.safety`).

This stage comes after ``lower/`` and ``backends/`` (it reads the lowered program through the
Python reference) and before ``sim/`` and ``robust/``, which use it.
"""

from __future__ import annotations

import weakref

from ..control.design import design

_CACHE: dict = {}
_LAST: dict = {}


def design_of(spec):
    """The spec's Design, kept for the last spec asked in this process (by the spec's hash): a
    robustness run's chunks, a tuning candidate's screen and closed loops, and certification's
    cases on a worker design it once."""
    key = spec.sha256()
    if key not in _LAST:
        _LAST.clear()
        _LAST[key] = design(spec)
    return _LAST[key]


def cached(obj, key: str, make):
    """``make()`` computed once per live ``obj`` (a frozen Design: nothing is written onto it)."""
    slot = (id(obj), key)
    hit = _CACHE.get(slot)
    if hit is not None and hit[0]() is obj:
        return hit[1]
    value = make()
    _CACHE[slot] = (weakref.ref(obj, lambda _r, s=slot, c=_CACHE: c.pop(s, None)), value)  # c: at exit too
    return value
