"""The search of ``hcsynth tune`` (docs/method.md, "Tuning"): every candidate scored on one set
of draws (common random numbers), cheap screens before expensive ones, pattern search from
seeded starts in the knobs' natural coordinates, the finalists certified and re-checked on
fresh draws.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..analysis import design_of
from ..analysis.certify import certify, corner_radius
from ..control.design import design
from ..errors import HcsynthError, SpecError
from ..robust.report import CERTIFIED, Requirement, spec_requirements
from ..robust.run import robustness
from ..robust.summary import PROBABILITIES, measured, summary_metrics
from . import knobs as kn
from .knobs import DEFAULT_OBJECTIVE

STEP_START, STEP_END = 0.125, 1.0 / 512  # pattern-search steps, in units of each coordinate's range
FINALISTS = 3  # candidates certified and re-checked on fresh draws before one is given up
CERTIFY_BOXES = 2000  # a finalist's certificate: boxes per case before it counts as not proved
CERTIFY_RESOLUTION = 512  # ... and how finely a box may be split (certify's default 64 leaves a delay-aware
#                           scheduled design's edge cases unproved that 512 proves)
EXPLORE_SHARE = 0.3  # of the budget: points drawn in the knobs' box before the pattern searches
STAGES = ("refused", "linear", "corners", "closed loop")  # how far a candidate got: the last screen it reached


@dataclass
class Candidate:
    """One evaluated design: its coordinates, how far it got, the objective and every
    requirement's value on the common draws, and its violation (0: every requirement the
    search measures holds)."""

    index: int
    start: int
    x: np.ndarray
    stage: str
    objective: float | None
    values: dict
    violation: float
    note: str = ""
    sense: float = 1.0  # -1.0 when the objective is maximized

    @property
    def feasible(self) -> bool:
        return self.stage == "closed loop" and self.violation == 0.0 and self.objective is not None

    def rank(self) -> tuple:
        """Smaller is better: feasible by objective (its sense), then by violation, refused last."""
        if self.feasible:
            return (0, self.sense * self.objective)
        return (2, 0.0) if self.stage == "refused" else (1, self.violation)


def violation(req: Requirement, value) -> float:
    """How far a requirement's value is from holding (0 when it holds), relative to its bound."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return 1.0e6
    if req.satisfied(value):
        return 0.0
    bound = req.value
    gap = value - bound if req.op in ("<", "<=") else bound - value if req.op in (">", ">=") else abs(value - bound)
    return max(gap, 0.0) / max(abs(bound), 1e-3) + 1e-9


@dataclass
class Problem:
    """What a candidate is scored on (sent to Dask workers whole)."""

    spec: object
    knobs: list
    requirements: list  # Requirement, the certified one left to the finalists
    objective: Requirement  # ``objective<=0``: its measured() reads the statistic
    samples: int
    seed: int
    engine: str
    corners: bool = False  # `certified` is required: the box's corners screened before any closed loop
    sense: float = 1.0  # 1.0: minimize the objective; -1.0: maximize it

    def evaluate(self, x: np.ndarray, index: int, start: int) -> Candidate:
        values: dict = {}
        try:
            # with the draws the runs below use (their spec), so that they find this design made
            spec = kn.apply(self.knobs, self.spec, x).replace(uncertainty={"samples": self.samples, "seed": self.seed})
            d = design_of(spec)
        except HcsynthError as e:
            return Candidate(index, start, x, "refused", None, values, math.inf, str(e).splitlines()[0][:200])
        screen = robustness(spec, samples=self.samples, seed=self.seed, engine=self.engine, analysis="linear")
        linear = screen.summary
        early = [r for r in self.requirements if measured(r.name.partition(".")[0], "linear")]
        for r in early:
            values[r.text] = r.measured(linear)
        v = sum(violation(r, values[r.text]) for r in early)
        if v > 0.0:  # the linear screen fails: no closed loop is simulated
            return Candidate(index, start, x, "linear", None, values, v + 1.0, "fails the linear screen")
        if self.corners:  # what certify tries first: a loop unstable at a corner of the box is refuted
            rho = corner_radius(d)
            if rho > 1.0:
                return Candidate(index, start, x, "corners", None, values, 1.0 + (rho - 1.0) * 100.0,
                                 f"unstable at a corner of the certified box (spectral radius {rho:.6g})")
        full = robustness(spec, samples=self.samples, seed=self.seed, engine=self.engine, analysis="both",
                          linear=screen, worst_reference=False).summary  # the screen's analysis, not done again
        for r in self.requirements:
            values[r.text] = r.measured(full)
        v = sum(violation(r, values[r.text]) for r in self.requirements)
        obj = self.objective.measured(full)
        obj = float(obj) if obj is not None and math.isfinite(obj) else None
        return Candidate(index, start, x, "closed loop", obj, values, v if obj is not None else v + 1.0,
                         sense=self.sense)


def pattern_search(problem: Problem, first: Candidate, budget: int, start: int, first_index: int) -> list[Candidate]:
    """Compass search from the candidate ``first`` (scored already) in the unit box of the
    knobs' bounds: poll each coordinate at +-step (a discrete one at each of its other levels,
    the nearest first), in turn from the one after the last move, move to the first better
    candidate (doubling the step, up to its start, after a move), halve the step when a whole
    round finds none, until
    the step is below STEP_END or ``budget`` new candidates were evaluated (returned; ``first``
    is not among them; a point polled again is not evaluated again). Deterministic."""
    lo, hi = kn.bounds(problem.knobs)
    span = hi - lo
    disc = kn.discrete(problem.knobs)
    unit = np.where(span > 0, span, 1.0)
    u = np.clip((first.x - lo) / unit, 0.0, 1.0)
    out: list[Candidate] = []
    seen = {tuple(np.round(u, 12))}
    best = first
    step = STEP_START
    j0 = 0  # the coordinate polled first: the one after the last move (every one gets its turn)
    while step >= STEP_END and len(out) < budget:
        moved = False
        for jj in range(len(u)):
            j = (j0 + jj) % len(u)
            if disc[j]:  # every other level, the nearest first
                here = round(u[j] * unit[j])
                moves = sorted((k for k in range(int(unit[j]) + 1) if k != here), key=lambda k: (abs(k - here), -k))
                values = [k / unit[j] for k in moves]
            else:
                values = [min(1.0, u[j] + step), max(0.0, u[j] - step)]
            for value in values:
                if len(out) >= budget:
                    break
                v = u.copy()
                v[j] = value
                key = tuple(np.round(v, 12))
                if v[j] == u[j] or key in seen:
                    continue
                seen.add(key)
                c = problem.evaluate(lo + v * span, first_index + len(out), start)
                out.append(c)
                if c.rank() < best.rank():
                    best, u, moved = c, v, True
                    break
            if moved:
                j0 = j + 1
                step = min(STEP_START, 2.0 * step)  # a move that paid: the next polls reach further
                break
        if not moved:
            step /= 2.0
    return out


def _run_start(problem: Problem, first: Candidate, budget: int, start: int, first_index: int) -> list[Candidate]:
    return pattern_search(problem, first, budget, start, first_index)


def _explore(problem: Problem, xs: list, first_index: int) -> list[Candidate]:
    """The exploration's candidates ``xs`` (indices from ``first_index``), scored in order."""
    return [problem.evaluate(x, first_index + i, 0) for i, x in enumerate(xs)]


@dataclass
class TuneResult:
    """What ``hcsynth tune`` found: the tuned ``spec`` (None when nothing met the requirements
    within the budget), the ``trace`` of every candidate, the winner, its fresh-draw summary and
    certificate, the knobs moved and left out, and the closest candidate when infeasible."""

    spec: object
    trace: list
    knobs: list
    left_out: list
    requirements: list
    objective: str
    best: Candidate | None
    fresh: dict | None
    certificate: dict | None
    closest: Candidate | None
    seconds: float
    settings: dict = field(default_factory=dict)


#: required of every tuned design unless a requirement on p_force_limit says otherwise: no draw's
#: closed loop exceeds the spec's limits.force_max (a search left free would trade it for speed)
IMPLIED = "p_force_limit<=0"


def tune(spec, require=(), objective: str = DEFAULT_OBJECTIVE, free=None, budget: int = 60, starts: int = 3,
         samples: int = 200, seed: int = 0, fresh_samples: int = 2000, workers: int = 0, scheduler=None,
         engine: str = "auto", progress=None, maximize: bool = False) -> TuneResult:
    """Search the design knobs of ``spec`` (``free``: which, of :data:`hcsynth.tuning.knobs.KNOBS`;
    None: all the spec allows) to minimize ``objective`` (a robustness statistic, e.g.
    ``rise_time_s.p95``; with ``maximize``, to maximize it, e.g. ``phase_margin_deg.p5``) over
    the spec's uncertainty subject to every requirement of ``require`` (the robustness grammar
    and ``certified``; :data:`IMPLIED` unless one of them is on ``p_force_limit``), within
    ``budget`` candidates: a share EXPLORE_SHARE explored (the spec's own design and points
    drawn with ``seed``), then ``starts`` pattern searches, from the spec's own design and the
    best of the others; each candidate scored on the same
    ``samples`` draws; the best few certified (when asked) and re-checked on
    ``fresh_samples`` other draws (seed + 1). ``workers``/``scheduler``: one Dask task a
    search. Deterministic for a seed.

    Examples
    --------
    >>> from hcsynth import load_spec
    >>> from hcsynth import tune
    >>> spec = load_spec("examples/robust-hc-p5.yaml").replace(uncertainty={"samples": 16})
    >>> res = tune(spec, require=["p_unstable<=0.9", "p_force_limit<=0.5"], free=["Qp"], budget=3, starts=1,
    ...            samples=16, fresh_samples=16, engine="numpy")
    >>> res.spec is not None, len(res.trace)
    (True, 3)
    """
    t0 = time.perf_counter()
    say = progress or (lambda _msg: None)
    if spec.uncertainty is None:
        raise SpecError(spec.source, "uncertainty", "nothing (missing)", "an uncertainty: block to tune over")
    for name, v, low in (("budget", budget, 1), ("starts", starts, 1), ("samples", samples, 1),
                         ("fresh_samples", fresh_samples, 1)):
        if isinstance(v, bool) or not isinstance(v, int) or not low <= v <= 10**7:
            raise SpecError("<arguments>", f"--{name.replace('_', '-')}", repr(v), f"an integer from {low} to 10^7")
    reqs = [Requirement(r) if isinstance(r, str) else r for r in require]
    for r in reqs:
        if not r.robustness:
            raise SpecError("<arguments>", "--require", repr(r.text),
                            "a requirement a robustness run measures (the dossier's are hcsynth report's)")
    reqs = spec_requirements(spec, robustness_only=True) + reqs  # the spec's own, then the command line's
    if not any(r.name == "p_force_limit" for r in reqs):  # the spec's own safety limit holds unless said otherwise
        reqs.append(Requirement(IMPLIED))
    allowed = ("a probability (" + ", ".join(PROBABILITIES) + ") or METRIC.STAT with METRIC one of "
               + ", ".join(summary_metrics()) + " and STAT one of p5, p50, p95, min, max, e.g. " + DEFAULT_OBJECTIVE)
    try:
        obj = statistic(objective)
    except SpecError:
        raise SpecError("<arguments>", "--objective", repr(objective), allowed) from None
    if obj.name.partition(".")[0] not in _objectives():
        raise SpecError("<arguments>", "--objective", repr(objective), allowed)
    knob_list, left = kn.knobs(spec, free)
    if not isinstance(maximize, bool):
        raise SpecError("<arguments>", "maximize", repr(maximize), "True or False")
    problem = Problem(spec, knob_list, [r for r in reqs if r.name != CERTIFIED], obj, samples, seed, engine,
                      corners=any(r.name == CERTIFIED for r in reqs), sense=-1.0 if maximize else 1.0)
    lo, hi = kn.bounds(knob_list)
    rng = np.random.default_rng(seed)
    x_spec = np.clip(kn.read(knob_list, spec), lo, hi)
    # exploration: the spec's own design and points drawn in the knobs' box, each through the
    # screens (an infeasible one stops at the cheap linear screen); the best `starts` distinct
    # ones start the pattern searches, which share the rest of the budget
    n_explore = min(budget, max(starts, int(budget * EXPLORE_SHARE)))
    explore_x = [x_spec] + [kn.draw(knob_list, rng) for _ in range(n_explore - 1)]
    say(f"tune: {len(knob_list)} knob(s) ({', '.join(k.name for k in knob_list)}), budget {budget}: "
        f"{n_explore} explored, then {starts} pattern search(es); {samples} draws a candidate")
    on_cluster = bool(workers or scheduler)
    if on_cluster:  # the exploration in chunks, two a worker, merged in order (the same trace)
        from ..robust.cluster import map_on_cluster

        def chunked(n_workers):
            cuts = np.linspace(0, n_explore, min(n_explore, 2 * n_workers) + 1).round().astype(int)
            return [(explore_x[a:b], int(a)) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]

        parts, _ = map_on_cluster(_explore, problem, chunked, workers, scheduler, say, "hcsynth-tune-explore",
                                  "tune exploration")
        explored = [c for part in parts for c in part]
    else:
        explored = []
        for i, x in enumerate(explore_x):
            explored.append(problem.evaluate(x, i, 0))
            if (i + 1) % 10 == 0 or i + 1 == n_explore:
                good = sum(c.feasible for c in explored)
                say(f"tune: explored {i + 1}/{n_explore}, {good} meeting the requirements on the common draws")
    # the spec's own design starts the first search (unless refused: the user's starting point
    # is a design for the task, often a step away from a feasible one), the best explored the rest
    order = sorted(range(n_explore),
                   key=lambda i: (explored[i].stage == "refused" or i != 0, explored[i].rank()))[:starts]
    rest = budget - n_explore
    per = rest // max(1, len(order))
    jobs = [(explored[i], per + (1 if k < rest - per * len(order) else 0), k + 1, 0)
            for k, i in enumerate(order) if per > 0 or k < rest]
    if on_cluster:
        results, _ = map_on_cluster(_run_start, problem, jobs, workers, scheduler, say, "hcsynth-tune", "tune")
    else:
        results = []
        for j in jobs:
            results.append(_run_start(problem, *j))
            best = min(results[-1], key=Candidate.rank)
            say(f"tune: search {j[2]}/{len(jobs)}: {len(results[-1])} candidates, best "
                + (f"{objective} = {best.objective:.4g}" if best.feasible else f"violation {best.violation:.3g}"))
    results = [explored] + results
    trace = [c for part in results for c in part]
    for i, c in enumerate(trace):
        c.index = i
    best_of = sorted((min(part, key=Candidate.rank) for part in results if part), key=Candidate.rank)
    finalists = [c for c in sorted(trace, key=Candidate.rank) if c.feasible]
    seen, picked, kinds = set(), [], set()
    disc = kn.discrete(knob_list)
    for c in best_of + finalists:  # each start's best first, then the others by rank
        key = tuple(np.round(c.x, 12))
        if c.feasible and key not in seen:
            seen.add(key)
            picked.append(c)
    # the finalists differ in their discrete levels where they can: a family of designs the
    # certificate cannot prove does not use up every try
    order = []
    for c in picked:
        kind = tuple(np.round(c.x[disc]))
        if kind not in kinds:
            kinds.add(kind)
            order.append(c)
    first = {id(c) for c in order}
    picked = order + [c for c in picked if id(c) not in first]
    winner = fresh = cert = None
    for c in picked[:FINALISTS]:
        cand = kn.apply(knob_list, spec, c.x)
        if any(r.name == CERTIFIED for r in reqs):
            say(f"tune: certifying candidate {c.index} ({', '.join(f'{n} = {v}' for n, v in kn.labels(knob_list, c.x))})")
            from ..analysis.certify import as_json

            mapper = None
            if on_cluster:
                from ..robust.cluster import certify_mapper

                mapper = certify_mapper(workers, scheduler, f"hcsynth-tune-certify-{cand.sha256()[:16]}")
            cj = as_json(certify(design(cand), bounds=False, mapper=mapper, box_budget=CERTIFY_BOXES,
                                   resolution=CERTIFY_RESOLUTION))
            if cj["verdict"] != "proved":
                c.note = f"certify: {cj['verdict']}"
                continue
        else:
            cj = None
        say(f"tune: candidate {c.index} on {fresh_samples} fresh draws (seed {seed + 1})")
        fs = robustness(cand, samples=fresh_samples, seed=seed + 1, engine=engine, analysis="both", workers=workers,
                        scheduler=scheduler).summary
        if cj is not None:
            fs = {**fs, "certificate": cj}
        if all(r.holds(fs) for r in reqs):
            winner, fresh, cert = c, fs, cj
            break
        c.note = "fails on fresh draws: " + ", ".join(r.text for r in reqs if not r.holds(fs))
    closest = None if winner else min(trace, key=Candidate.rank)
    tuned = kn.apply(knob_list, spec, winner.x) if winner else None
    changed, kept = _diff(spec, tuned) if tuned is not None else ({}, [])
    return TuneResult(spec=tuned, trace=trace, knobs=knob_list,
                      left_out=left, requirements=reqs, objective=objective, best=winner, fresh=fresh,
                      certificate=cert, closest=closest, seconds=time.perf_counter() - t0,
                      settings={"budget": budget, "starts": starts, "samples": samples, "seed": seed,
                                "fresh_samples": fresh_samples, "engine": engine, "maximize": maximize,
                                "changed": changed, "kept": kept})


def _diff(base, tuned) -> tuple[dict, list]:
    """({dotted key: (old, new)} of every key the tuned spec changes, [the keys it writes out only
    to keep the value ``base`` implied without them: the true delay that followed the designed one])."""
    def flat(data, prefix=""):
        out = {}
        for k, v in data.items():
            out.update(flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
        return out

    a, b = flat(base.as_mapping()), flat(tuned.as_mapping())
    kept = [k for k in b if k not in a and _implied(base, k, b[k])]
    return {k: (a.get(k), b.get(k)) for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k) and k not in kept}, kept


def _changed(base, tuned) -> dict:
    return _diff(base, tuned)[0]


def _kept(base, tuned) -> list:
    return _diff(base, tuned)[1]


def _implied(base, path: str, value) -> bool:
    obj = base
    for part in path.split("."):
        obj = getattr(obj, part, None)
        if obj is None:
            return False
    return obj == value


def statistic(name: str) -> Requirement:
    """The robustness statistic ``name`` (METRIC.STAT or a probability), read as the
    requirements read it: its ``measured(summary)`` is the value."""
    return Requirement(f"{name}<=0")


def _objectives() -> tuple[str, ...]:
    return tuple(PROBABILITIES) + tuple(summary_metrics())
