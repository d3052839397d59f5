"""The analysis of a lowered controller: what it is at a frozen scheduling variable and its
margins over the force range (:mod:`.schedule`), the true loop of a simulation or of a drawn
sample (:mod:`.true_loop`), and the safety verdicts of a closed-loop run (:mod:`.safety`).

This stage comes after ``lower/`` and ``backends/`` (it reads the lowered program through the
Python reference) and before ``sim/`` and ``robust/``, which use it.
"""

from __future__ import annotations

import weakref

_CACHE: dict = {}


def cached(obj, key: str, make):
    """``make()`` computed once per live ``obj`` (a frozen Design: nothing is written onto it)."""
    slot = (id(obj), key)
    hit = _CACHE.get(slot)
    if hit is not None and hit[0]() is obj:
        return hit[1]
    value = make()
    _CACHE[slot] = (weakref.ref(obj, lambda _r, s=slot, c=_CACHE: c.pop(s, None)), value)  # c: at exit too
    return value
