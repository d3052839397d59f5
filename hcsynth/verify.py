"""Compile the generated controller and compare it with the Python reference.

The generated sources are compiled (C under the strict warning flags) into a shared
library and loaded with ctypes, so the compiled step runs inside the same closed
loop as the Python reference. Two cases are compared:

- the spec's closed-loop simulation, the compiled controller in the loop;
- a replay of random, huge, NaN and Inf inputs, with re-initializations: commands,
  active states and fault bits, sample by sample.

Both printed targets perform the reference's arithmetic in the same order, so they
agree to the last bit.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass

import numpy as np

from .backends.build import CompiledController, build_shared
from .backends.python import PythonController
from .lower.model import lower
from .sim.simulate import simulate

REINIT = -1e300  # an r of this value re-initializes the controller with y (fault replay)
ENGAGE = -2e300  # ... engages it from y and the last command times 0.5 (a life cycle's hand-over)


def drive(ctrl, y0: float, pairs: np.ndarray):
    """Feed (y, r) pairs to a controller: (u, p, faults) per sample, the faults with the mode and the
    modes entered beside them (columns faults, mode, entered) when the controller has a life cycle;
    r == REINIT re-inits with y, r == ENGAGE engages from y."""
    ctrl.init(y0)
    n = len(pairs)
    life = bool(getattr(ctrl, "lifecycle", False))
    u, p = np.empty(n), np.empty(n)
    f = np.empty((n, 3) if life else n, dtype=np.int64)
    last = 0.0
    with np.errstate(all="ignore"):
        for k, (y, r) in enumerate(pairs):
            if r == REINIT:
                ctrl.init(y)
                u[k] = last = 0.0
            elif r == ENGAGE and life:
                ctrl.engage(y, 0.5 * last)
                u[k] = last = 0.5 * last
            else:
                u[k] = last = float(ctrl.step(y, r))
            p[k] = ctrl.active_state
            f[k] = (ctrl.faults, ctrl.mode, ctrl.entered) if life else ctrl.faults
    return u, p, f


def fault_inputs(d, steps: int = 10000, seed: int = 1) -> tuple[float, np.ndarray]:
    """Random, huge, NaN and Inf inputs, stretches of normal operation, and re-inits."""
    rng = np.random.default_rng(seed)
    F = d.spec.force
    y = F * (1 + 0.2 * rng.standard_normal(steps))
    r = np.full(steps, F)
    kinds = rng.integers(0, 12, steps)
    specials = np.array([np.nan, np.inf, -np.inf, 1e300, -1e300, 1e38, 3e38, -5e37, 1e20, 0.0, -F])
    for kind, arr in ((0, y), (1, r)):
        sel = kinds == kind
        arr[sel] = specials[rng.integers(0, len(specials), sel.sum())]
    sel = kinds == 2
    y[sel] = rng.uniform(-1e3, 1e3, sel.sum())
    sel = kinds == 3
    r[sel] = rng.uniform(0.0, 50.0, sel.sum())
    reinit = rng.random(steps) < 0.002
    r[reinit] = REINIT
    y[reinit] = np.where(rng.random(reinit.sum()) < 0.3, np.nan, F * rng.random(reinit.sum()))
    life = d.spec.lifecycle
    if life is not None:  # stretches out of contact (y 0, then a slow rise) and hand-overs
        for start in rng.integers(0, steps - 400, 12):
            length = int(rng.integers(life.loss_samples, life.loss_samples + 200))
            y[start:start + length] = 0.0
            y[start + length:start + length + 100] = np.linspace(0.0, 2.0 * life.contact_force, 100)
        engage = (rng.random(steps) < 0.002) & ~reinit
        r[engage] = ENGAGE
        y[engage] = np.where(rng.random(engage.sum()) < 0.2, np.inf, F * rng.random(engage.sum()))
    return F * 0.1, np.column_stack([y, r])


@dataclass(frozen=True)
class Comparison:
    case: str
    target: str
    precision: str
    steps: int
    max_abs_diff: float  # max |u - u_ref|
    max_rel_diff: float  # ... relative to the command range max |u_ref|
    faults_equal: bool
    all_finite: bool
    tolerance: float
    active_state_rel_diff: float = 0.0  # max |p - p_ref| relative to max |p_ref|
    modes_equal: bool = True  # the life cycle's mode after every sample (lifecycle), else True

    @property
    def ok(self) -> bool:
        return (self.max_rel_diff <= self.tolerance and self.active_state_rel_diff <= self.tolerance
                and self.faults_equal and self.all_finite and self.modes_equal)


def _against_reference(case: str, target: str, precision: str, ref, got, tolerance: float,
                       modes=(None, None)) -> Comparison:
    """Commands, active states and fault bits (and modes) of a compiled run against the reference's."""
    (u0, p0, f0), (u1, p1, f1) = ref, got
    scale = max(float(np.max(np.abs(u0))), 1e-300) if len(u0) else 1.0
    diff = float(np.max(np.abs(u1 - u0))) if len(u0) else 0.0
    p0, p1 = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    pscale = max(float(np.max(np.abs(p0))), 1e-300) if len(p0) else 1.0
    pdiff = float(np.max(np.abs(p1 - p0))) / pscale if len(p0) else 0.0
    return Comparison(case=case, target=target, precision=precision, steps=len(u0), max_abs_diff=diff,
                      max_rel_diff=diff / scale, faults_equal=bool(np.array_equal(f0, f1)),
                      all_finite=bool(np.all(np.isfinite(u1))), tolerance=tolerance,
                      active_state_rel_diff=pdiff,
                      modes_equal=modes[0] is None or bool(np.array_equal(modes[0], modes[1])))


def verify(d, targets=("c",), precision: str | None = None, progress=None) -> list[Comparison]:
    """Generate, compile and run each target; compare with the Python reference.

    Examples
    --------
    >>> from hcsynth import design, load_spec, verify
    >>> results = verify(design(load_spec("examples/paper-hc-p5.yaml")))
    >>> [(c.case, c.max_abs_diff, c.ok) for c in results]
    [('closed loop', 0.0, True), ('faults and random inputs', 0.0, True)]
    """
    model = lower(d, precision)
    precision, tol = model.numeric.name, model.numeric.tolerance
    say = progress or (lambda _msg: None)
    say(f"Python reference: closed loop and fault replay ({precision})")
    ref_loop = simulate(d, controller=PythonController(model))
    y0, pairs = fault_inputs(d)
    ref_faults = drive(PythonController(model), y0, pairs)
    results = []
    with tempfile.TemporaryDirectory(prefix="hcsynth-verify-") as work:
        for target in targets:
            say(f"compiling the {target} target ({precision})")
            lib = build_shared(model, target, work)
            ctrl = CompiledController(lib, model)
            say(f"{target}: {len(ref_loop.t)} closed-loop samples")
            loop = simulate(d, controller=ctrl)
            results.append(_against_reference("closed loop", target, precision, (ref_loop.u, ref_loop.p, ref_loop.faults),
                                   (loop.u, loop.p, loop.faults), tol, (ref_loop.mode, loop.mode)))
            say(f"{target}: {len(pairs)} samples of faults and random inputs")
            results.append(_against_reference("faults and random inputs", target, precision, ref_faults,
                                   drive(ctrl, y0, pairs), tol))
    return results
