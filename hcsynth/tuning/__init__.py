"""``hcsynth tune``: search the design knobs to meet requirements over the uncertainty
(docs/method.md, "Tuning"): :mod:`.knobs` (what moves, in which coordinates), :mod:`.search`
(the candidates, the screens, the pattern search, the finalists), :mod:`.output` (the tuned
spec, the trace, the JSON)."""
