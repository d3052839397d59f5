"""The Python backend: the controller model evaluated, one sample at a time or on a batch.

One interpreter (:func:`evaluate`) runs the straight-line program on Python/numpy
scalars or on numpy arrays (one element per closed loop), forming every sum in the
order of :func:`hcsynth.lower.program.tree`, exactly as the printed C parenthesizes
it: the scalar reference agrees with the compiled C bit for bit, and so does every
element of a batch. One routine (:meth:`PythonController.step`) applies the model's
safety rules (see :mod:`hcsynth.lower.model`) to scalars and arrays alike.
"""

from __future__ import annotations

import functools

import numpy as np

from ...lower.lifecycle import MODE
from ...lower.model import FAULT, ControllerModel
from ...lower.program import Assign, Term, tree


def compile_program(assigns: tuple[Assign, ...], real) -> list:
    """The assignments as (target, recip, evaluator) for :func:`evaluate`.

    Each sum is a tree of closures in the order of :func:`hcsynth.lower.program.tree`; a
    leaf's value is coefficient * a * b, the multiply by a unit coefficient (+-1) folded into a
    sign (the operations, and so the roundings, of the printed C).
    """
    def leaf(c, unit: bool, a, b):
        if a is None:
            return lambda env: c
        if unit and c < 0:
            return (lambda env: -env[a]) if b is None else (lambda env: -env[a] * env[b])
        if unit:
            return (lambda env: env[a]) if b is None else (lambda env: env[a] * env[b])
        return (lambda env: c * env[a]) if b is None else (lambda env: c * env[a] * env[b])

    def build(node):
        if isinstance(node, Term):
            return leaf(real(node.coef), abs(node.coef) == 1.0, node.a, node.b)
        left, right = build(node[0]), build(node[1])
        return lambda env: left(env) + right(env)

    return [(a.target, a.recip, a.terms[0].a if a.recip else build(tree(a.terms))) for a in assigns]


def evaluate(code: list, env: dict, one=1.0) -> None:
    """Run a compiled straight-line program on ``env`` (scalars, or arrays for a batch)."""
    for target, recip, node in code:
        env[target] = one / env[node] if recip else node(env)


#: how the Python backend evaluates each rule test of hcsynth.lower.model.RULE_TESTS:
#: (y, r, command, new states, limit) -> True where the rule applies
TESTS = {
    "force_above": lambda y, r, v, nxt, lim: y > lim,
    "input_nonfinite": lambda y, r, v, nxt, lim: ~(np.isfinite(y) & np.isfinite(r)),
    "input_implausible": lambda y, r, v, nxt, lim: np.abs(y) > lim,
    "result_nonfinite": lambda y, r, v, nxt, lim: ~functools.reduce(np.logical_and, [np.isfinite(a) for a in nxt],
                                                                    np.isfinite(v)),
    "command_beyond": lambda y, r, v, nxt, lim: (v > lim) | (v < -lim),
}


def _pick(cond, a, b):
    """np.where for one closed loop: the chosen value itself, its type kept."""
    return a if cond else b


class PythonController:
    """The model's controller in Python: the reference of every compiled backend.

    Parameters
    ----------
    model : ControllerModel
    batch : int, optional
        Run ``batch`` closed loops at once (numpy arrays of the model's dtype); by
        default one, on scalars.

    The interface is the generated C's: ``init(y0)``, ``step(y, r) -> u``, ``faults``,
    ``active_state`` (and ``filtered_reference`` with design.reference_filter).
    """

    def __init__(self, model: ControllerModel, batch: int | None = None):
        self.model = model
        num = model.numeric
        self.batch = batch
        prog = model.program
        self._code = compile_program(prog.assigns, num.scalar)
        self._sched = None
        if prog.schedule is not None:
            sc = prog.schedule
            self._sched = (num.array(sc.grid), num.array(sc.inv), num.array(sc.tables), num.array(sc.deltas))
        self._cov_code = compile_program(prog.covariance, num.scalar)
        self._one = num.scalar(1.0)
        self._pick = _pick if batch is None else np.where
        self._all = bool if batch is None else np.all
        if batch is None:
            self._cast = num.scalar
        else:
            self._cast = lambda v: np.broadcast_to(num.array(v), (batch,)).copy()
        self._rules = [(rule, None if rule.limit is None else num.scalar(rule.limit)) for rule in model.rules]
        self.force_valid_max = None if model.force_valid_max is None else num.scalar(model.force_valid_max)
        self.state: dict = {}
        self.P: dict = {}
        self.K: dict = {}
        self.gain_frozen = False
        self.u = self._cast(0.0)
        self.faults = 0
        life = model.lifecycle
        self._life = None
        if life is not None:
            self._life = {"drive": compile_program(life.drive, num.scalar),
                          "velocity": compile_program(life.velocity, num.scalar),
                          "engage": compile_program(life.engage, num.scalar),
                          "levels": {t.source: num.scalar(t.level) for t in life.transitions}}
        self.lifecycle = life is not None
        self.mode = MODE["CONTACT"]  # without a life cycle: always the force law
        self.entered = 0
        self.count = 0
        self.vh = self._cast(0.0)

    def _plausible(self, y):
        """The safety rules' plausibility test: y finite and, with limits.force_valid_max
        set, within +-force_valid_max."""
        fin = np.isfinite(y)
        return fin if self.force_valid_max is None else fin & (np.abs(y) <= self.force_valid_max)

    def init(self, y0) -> None:
        """xa(0) = w y0 in the controller's precision; u = 0; faults cleared (a non-finite
        y0 counts as 0 and sets NONFINITE_INPUT; one beyond +-force_valid_max counts as 0 and
        sets IMPLAUSIBLE_INPUT)."""
        y0 = self._cast(y0)
        fin = np.isfinite(y0)
        plausible = self._plausible(y0)
        y0 = self._pick(plausible, y0, self._cast(0.0))
        self.faults = self._pick(fin, 0, FAULT["NONFINITE_INPUT"]) | self._pick(fin & ~plausible,
                                                                              FAULT["IMPLAUSIBLE_INPUT"], 0)
        real = self.model.numeric.scalar
        self.state = {f"xa{i}": (y0 if w == 1.0 else real(w) * y0) for i, w in enumerate(self.model.initial_weights)}
        prog = self.model.program
        self.state.update({k: (y0 if how == "start" else self._cast(0.0)) for k, how in zip(prog.ref_state, prog.ref_init)})
        self.P = {k: self._cast(v) for k, v in self.model.initial_covariance}
        self.K = {k: self._cast(0.0) for k in self.model.program.gains}
        self.gain_frozen = False if self.batch is None else np.zeros(self.batch, bool)
        self.u = self._cast(0.0)
        if self._life is not None:  # hcsynth.lower.lifecycle: in contact if y0 shows the contact force
            level = self.model.numeric.scalar(self.model.lifecycle.contact_force)
            self.mode = self._pick(y0 >= level, MODE["CONTACT"], MODE["APPROACH"])
            self.entered = self.mode
            self.count = 0 if self.batch is None else np.zeros(self.batch, np.int64)
            self.vh = self._cast(0.0)

    def _covariance(self):
        """(gain, next covariance) of eq. 35; the stored ones where P is at its fixed point."""
        prog = self.model.program
        if not prog.covariance or self._all(self.gain_frozen):
            return dict(self.K), dict(self.P)
        env = dict(self.P)
        evaluate(self._cov_code, env, self._one)
        pick, frozen = self._pick, self.gain_frozen
        return ({g: pick(frozen, self.K[g], env[g]) for g in prog.gains},
                {c: pick(frozen, self.P[c], env[n]) for c, n in zip(prog.cov_state, prog.cov_next)})

    def step(self, y, r):
        """One sample: the applied command u(k), never NaN or Inf."""
        prog = self.model.program
        pick = self._pick
        y, r = self._cast(y), self._cast(r)
        with np.errstate(all="ignore"):
            gain, P_next = self._covariance()
            env = dict(self.state)
            env.update(gain)
            env["y"], env["r"], env["u"] = y, r, self.u
            if self._sched is not None:
                env.update(self.scheduled_coefficients(env[prog.schedule.variable], r))
            evaluate(self._code, env, self._one)
            v = env[prog.command]
            names = prog.state + prog.ref_state
            nxt = [env[k] for k in prog.next_state + prog.ref_next]
            law = True
            if self._life is not None:  # out of contact: the approach drive, the estimate frozen
                law = self.mode == MODE["CONTACT"]
                drive = {"vh": self.vh}
                evaluate(self._life["drive"], drive, self._one)
                v = pick(law, v, drive["ud"])
                nxt = [pick(law, x, self.state[k]) for k, x in zip(names, nxt)]
            # the model's safety rules (hcsynth.lower.model.safety_rules), in their order
            bits, ok = 0, np.isfinite(y) | True  # ok: not discarded yet (a bool per loop)
            for rule, lim in self._rules:
                hit = TESTS[rule.test](y, r, v, nxt, lim)
                if rule.action == "flag":  # every sample, whatever else is wrong with it
                    bits = bits | pick(hit, FAULT[rule.fault], 0)
                elif rule.action == "discard":  # the first discarding rule names the fault
                    bits = bits | pick(ok & hit, FAULT[rule.fault], 0)
                    ok = ok & ~hit
                else:  # clamp the command of a sample that stands
                    high, low = ok & (v > lim), ok & (v < -lim)
                    bits = bits | pick(high | low, FAULT[rule.fault], 0)
                    v = pick(high, lim, pick(low, -lim, v))
        self.faults = self.faults | bits
        if prog.covariance:  # an exact fixed point of eq. 35 freezes the gain (not advanced out of contact)
            advanced = ok & law
            fixed = advanced
            for c in self.P:
                fixed = fixed & (P_next[c] == self.P[c])
            self.gain_frozen = self.gain_frozen | fixed
            self.P = {c: pick(advanced, P_next[c], self.P[c]) for c in self.P}
            self.K = {g: pick(advanced, gain[g], self.K[g]) for g in gain}
        self.state = {k: pick(ok, x, self.state[k]) for k, x in zip(prog.state + prog.ref_state, nxt)}
        self.u = pick(ok, v, self.u)
        if self._life is not None:
            self._life_after(y, ok)
        return self.u

    def _life_after(self, y, stood) -> None:
        """Steps 3 and 4 of a sample with a life cycle (hcsynth.lower.lifecycle): the velocity
        estimate advanced with the command returned, then the mode's transition."""
        pick = self._pick
        with np.errstate(all="ignore"):
            env = {"vh": self.vh, "u": self.u}
            evaluate(self._life["velocity"], env, self._one)
        fin = np.isfinite(env["vn"])
        self.faults = self.faults | pick(fin, 0, FAULT["NUMERIC"])
        self.vh = pick(fin, env["vn"], self.vh)
        mode, count, levels = self.mode, self.count, self._life["levels"]
        new_mode, new_count, engage = mode, count, False
        for t in self.model.lifecycle.transitions:
            here = stood & (mode == MODE[t.source])
            hit = (y >= levels[t.source] if t.test == "force_at_least" else
                   y < levels[t.source] if t.test == "force_below" else np.isfinite(y) | True)
            counted = pick(hit, count + 1, 0)
            fire = here & (counted >= t.samples)
            new_count = pick(here, pick(fire, 0, counted), new_count)
            new_mode = pick(fire, MODE[t.target], new_mode)
            self.entered = self.entered | pick(fire, MODE[t.target], 0)
            if t.engage:
                engage = engage | fire
        self.mode, self.count = new_mode, new_count
        if self.batch is not None or engage:
            self._engage_state(y, self.u, engage)

    def _engage_state(self, y, un, where) -> None:
        """The bumpless engage (hcsynth.lower.lifecycle) where ``where`` holds: the estimate from y
        and the command un, the last command un."""
        pick = self._pick
        env = {"y": y, "un": un}
        evaluate(self._life["engage"], env, self._one)
        zero = self._cast(0.0)
        for name, src in self.model.lifecycle.engaged:
            value = zero if src == "zero" else env[src]
            self.state[name] = pick(where, value, self.state[name])
        self.u = pick(where, un, self.u)

    def engage(self, y, u_now) -> None:
        """Hand over from an outside controller (``<prefix>_engage``): with y and u_now finite and
        y plausible, the bumpless engage from y and u_now (clamped to +-u_max, SATURATED), the
        velocity estimate 0 (the axis at rest), the mode CONTACT; otherwise NONFINITE_INPUT or
        IMPLAUSIBLE_INPUT and nothing else changes."""
        if self._life is None:
            raise AttributeError("engage: this controller has no lifecycle section")
        pick = self._pick
        y, un = self._cast(y), self._cast(u_now)
        fin = np.isfinite(y) & np.isfinite(un)
        go = fin & self._plausible(y)
        self.faults = (self.faults | pick(fin, 0, FAULT["NONFINITE_INPUT"])
                       | pick(fin & ~go, FAULT["IMPLAUSIBLE_INPUT"], 0))
        lim = self.model.u_max
        if lim is not None:
            lim = self.model.numeric.scalar(lim)
            high, low = go & (un > lim), go & (un < -lim)
            self.faults = self.faults | pick(high | low, FAULT["SATURATED"], 0)
            un = pick(high, lim, pick(low, -lim, un))
        self._engage_state(y, un, go)
        self.vh = pick(go, self._cast(0.0), self.vh)
        self.mode = pick(go, MODE["CONTACT"], self.mode)
        self.count = pick(go, 0, self.count)
        self.entered = self.entered | pick(go, MODE["CONTACT"], 0)

    def scheduled_coefficients(self, s, r=None) -> dict:
        """The interpolated coefficients: the loop's at its scheduling variable ``s``, the
        reference filter's at the reference ``r`` (default ``s``: a frozen point) (the rule of
        :class:`hcsynth.lower.program.Schedule`, in the controller's type)."""
        if self._sched is None:  # nothing scheduled (the same design at every force)
            return {}
        sc = self.model.program.schedule
        at = {sc.variable: s}
        for var in sc.variables:
            at.setdefault(var, s if r is None else r)
        where = {var: self._lookup(v) for var, v in at.items()}
        _, _, tab, dl = self._sched
        out = {}
        for j, (k, var) in enumerate(zip(sc.names, sc.on)):
            i, f = where[var]
            out[k] = tab[j, i] + f * dl[j, i]
        return out

    def _lookup(self, s):
        """(index, fraction) of scheduling variable ``s`` on the grid (scalar or per lane)."""
        grid, inv, _, _ = self._sched
        last = len(grid) - 1
        if self.batch is None:
            if not s > grid[0]:
                return 0, grid.dtype.type(0.0)
            if not s < grid[last]:
                return last, grid.dtype.type(0.0)
            i = int(np.searchsorted(grid, s, side="right")) - 1
            return i, (s - grid[i]) * inv[i]
        low = ~(s > grid[0])
        high = ~low & ~(s < grid[last])
        mid = ~low & ~high
        i = np.where(low, 0, np.where(high, last, np.searchsorted(grid, np.where(mid, s, grid[0]), side="right") - 1))
        return i, np.where(mid, (s - grid[i]) * inv[i], grid.dtype.type(0.0))

    @property
    def filtered_reference(self):
        """The reference the control law tracks: r through the reference filter (docs/method.md,
        "The reference filter"); None without one."""
        if not self.model.program.ref_state:
            return None
        return self.state["rp"] - self.state["rq"]  # rf = r - q (hcsynth.lower.program._reference)

    @property
    def active_state(self):
        """The active state p (the last component of the augmented estimate)."""
        return self.state[f"xa{self.model.order}"]
