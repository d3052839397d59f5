"""Many closed loops at once on numpy arrays: one controller against a batch of tissues,
robots and sensors (Monte Carlo; the robustness engine's fallback).

The controller is the model's program evaluated on arrays, one element per loop
(:class:`hcsynth.backends.python.PythonController` with ``batch``), with the same safety
rules; the tissues are the same law (:func:`hcsynth.physics.laws.tissue_force`) on
per-loop parameter arrays; the axis the same exact ZOH (per loop when its damping
differs); the metrics the same accumulator (:class:`hcsynth.sim.metrics.Metrics`).
Memory stays O(batch) whatever the duration. Each loop equals
:func:`hcsynth.sim.simulate.simulate` with that loop's tissue, robot and sensor.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..backends.python import PythonController
from ..lower.model import FAULT, lower
from ..physics.axis import advance, strain_input, surface_input, transitions
from ..physics.equilibrium import equilibria
from ..physics.laws import LAWS, Contact, tissue_force
from ..physics.surface import start_offsets
from ..spec import Reference
from .metrics import Metrics
from ..analysis.safety import DIVERGED_FORCE_N



@dataclass(frozen=True)
class Lanes:
    """The per-loop truth of a batch: every array has one element per loop.

    ``noise(k)`` gives the standard-normal sensor noise of every loop at step k (None:
    no noise); the measured force is F + bias + noise_std * noise(k).
    """

    model: str
    params: dict
    final: np.ndarray  # the set-point after the step [N]
    gain: np.ndarray | None = None  # true U-to-acceleration gain (default 1)
    velocity_damping: np.ndarray | None = None  # true Kv (default the design's)
    delay: np.ndarray | None = None  # true loop delay [samples] (default 0)
    bias: np.ndarray | None = None  # sensor bias [N] (default 0)
    noise_std: np.ndarray | None = None  # [N] (default 0)
    noise: object = None
    damping_exponent: str = "beta"
    surface_frequency: np.ndarray | None = None  # scales of the spec's surface sinusoids (default 1)
    surface_amplitude: np.ndarray | None = None

    @property
    def size(self) -> int:
        return len(self.final)

    def take(self, idx) -> "Lanes":
        """The loops ``idx`` alone (each loop's numbers do not depend on the others)."""
        def cut(v):
            return None if v is None else np.broadcast_to(np.asarray(v), (self.size,))[idx]

        noise = self.noise
        if noise is not None:
            noise = noise.take(idx) if hasattr(noise, "take") else (lambda k, f=noise: f(k)[idx])
        return Lanes(model=self.model, params={k: cut(v) for k, v in self.params.items()}, final=cut(self.final),
                     gain=cut(self.gain), velocity_damping=cut(self.velocity_damping), delay=cut(self.delay),
                     bias=cut(self.bias), noise_std=cut(self.noise_std), noise=noise,
                     damping_exponent=self.damping_exponent, surface_frequency=cut(self.surface_frequency),
                     surface_amplitude=cut(self.surface_amplitude))

    def own_surface(self, surface) -> bool:
        """Whether each loop has a surface of its own: drawn scales of the surface's sinusoids."""
        return self.surface_frequency is not None and bool(surface.motion)

    def surface(self, surface, steps: int, ts: float) -> tuple[np.ndarray, np.ndarray]:
        """The spec's surface at every sample: (steps,) for all loops alike, or (steps, loops) with
        the loops' own scales of its sinusoids (:meth:`own_surface`)."""
        if not self.own_surface(surface):
            return surface.samples(steps, ts)
        amp = np.ones(self.size) if self.surface_amplitude is None else self.surface_amplitude
        return surface.samples(steps, ts, np.broadcast_to(self.surface_frequency, (self.size,)),
                               np.broadcast_to(amp, (self.size,)))


@dataclass(frozen=True)
class BatchResult:
    metrics: dict  # name -> array (batch,), the keys of hcsynth.sim.metrics.Metrics.result
    faults: np.ndarray  # (batch,) fault bits seen
    kept: dict  # loop index -> {"F": array, "u": array} for the indices asked to keep
    flags: dict = field(default_factory=dict)  # diverged, contact_loss, force_limit, saturated: bool arrays


def run_lanes(d, lanes: Lanes, reference: Reference | None = None, duration: float | None = None, keep=(),
              precision: str | None = None, force_max: float | None = None) -> BatchResult:
    """Simulate design ``d`` against every loop of ``lanes`` (see :class:`Lanes`).

    Flags per loop: ``diverged`` (the force left [0, 1e6 N] or became non-finite: its
    integration stops there), ``contact_loss`` (F = 0 after first reaching 90 % of the
    set-point), ``force_limit`` (F above ``force_max``, default ``limits.force_max``),
    ``saturated`` (the command was clamped).
    """
    law = LAWS[lanes.model]
    batch = lanes.size
    sim = d.spec.simulation
    reference = reference or sim.reference
    duration = sim.duration if duration is None else duration
    force_max = d.spec.limits.force_max if force_max is None else force_max
    ts = d.sample_time
    n = int(round(duration / ts))
    p = {k: np.broadcast_to(np.asarray(lanes.params[k], dtype=float), (batch,)) for k in law.parameters}
    contact = Contact(lanes.model, p, lanes.damping_exponent)  # parameter arrays: the law broadcasts
    ones = np.ones(batch)
    kv = ones * d.spec.velocity_damping if lanes.velocity_damping is None else lanes.velocity_damping
    if law.lag or np.any(kv != kv[0]):
        E, e = transitions(lanes.model, p, kv, ts)
    else:  # one transition for all
        E, e = transitions(lanes.model, {k: v[:1] for k, v in p.items()}, kv[:1], ts)
        E, e = E[0], e[0]
    strain = strain_input(contact, ts)
    gain = ones if lanes.gain is None else lanes.gain
    delay = np.zeros(batch, dtype=np.int64) if lanes.delay is None else np.asarray(lanes.delay, dtype=np.int64)
    bias = 0.0 if lanes.bias is None else lanes.bias
    history = np.zeros((int(delay.max()) + 1, batch))  # the commands applied, newest in row k % rows
    xs, vs = lanes.surface(sim.surface, n + 1, ts)  # and at the end of the last sample (a lag law's force state)
    lag_surface = surface_input(contact, ts) if sim.surface.moving and law.lag else None
    dx, dv = start_offsets(sim, xs[0], vs[0])
    x0 = (equilibria(lanes.model, p, reference.initial, lanes.damping_exponent) if sim.start == "contact"
          else np.zeros(batch)) + dx
    state = [x0, np.zeros(batch) + dv] + ([reference.initial * ones] if law.lag else [])
    ctrl = PythonController(lower(d, precision), batch=batch)
    final = np.asarray(lanes.final, dtype=float)
    acc = Metrics(reference, batch, final=final)
    kept = {int(i): {"F": np.empty(n), "u": np.empty(n)} for i in keep}
    alive = np.ones(batch, dtype=bool)
    reached = np.zeros(batch, dtype=bool)
    lost = np.zeros(batch, dtype=bool)
    over = np.zeros(batch, dtype=bool)
    lanes_idx = np.arange(batch)
    rows = history.shape[0]
    for k in range(n):
        t = k * ts
        r = final if t >= reference.step_time else reference.initial * ones
        F = tissue_force(contact, state[0] - xs[k], state[1] - vs[k], state[2] if law.lag else None)
        bad = ~np.isfinite(F) | (F > DIVERGED_FORCE_N)
        if bad.any():  # a diverged loop stops where it left the physical range
            alive &= ~bad
            F = np.where(alive, F, 0.0)
            state = [np.where(alive, s, s0) for s, s0 in zip(state, [x0, dv * ones] + ([0.0 * ones] if law.lag
                                                                                        else []))]
        y = F + bias
        if lanes.noise is not None:
            y = y + lanes.noise_std * lanes.noise(k)
        if k == 0:
            ctrl.init(y)
        u = np.asarray(ctrl.step(y, r), dtype=float)
        acc.add(t, F[None, :], r)
        hit = t >= reference.step_time
        if hit:
            reached |= F >= 0.9 * final
            lost |= reached & alive & (F == 0.0)
        if force_max is not None:
            over |= alive & (F > force_max)
        for i, rec in kept.items():
            rec["F"][k] = F[i]
            rec["u"][k] = u[i]
        history[k % rows] = u
        applied = history[(k - delay) % rows, lanes_idx] if rows > 1 else u
        state = advance(E, e, state, gain * applied, strain,
                        (xs[k], xs[k + 1], lag_surface) if sim.surface.moving and law.lag else None)
    faults = np.asarray(ctrl.faults) * ones.astype(np.int64)
    flags = {"diverged": ~alive, "contact_loss": lost, "force_limit": over,
             "saturated": (faults & FAULT["SATURATED"]) != 0}
    return BatchResult(metrics=acc.result(), faults=faults, kept=kept, flags=flags)


def simulate_batch(d, model: str, params: dict, reference: Reference | None = None, duration: float | None = None,
                   keep=(), precision: str | None = None) -> BatchResult:
    """Simulate design ``d`` against tissues ``model`` with parameter arrays ``params`` (the
    robot and sensor of the spec's simulation block).

    Equal, tissue by tissue, to :func:`hcsynth.sim.simulate.simulate` with that tissue.
    """
    reference = reference or d.spec.simulation.reference
    return run_lanes(d, spec_lanes(d, model, params, reference), reference, duration, keep, precision)


def spec_lanes(d, model: str, params: dict, reference: Reference | None = None) -> Lanes:
    """The loops of :func:`simulate_batch`: tissues ``model`` with parameter arrays ``params``,
    each on the robot and sensor of the spec's simulation block, stepping to ``reference``'s final
    force (default the spec's)."""
    law = LAWS[model]
    batch = np.broadcast(*[np.asarray(params[k], dtype=float) for k in law.parameters]).shape[0]
    sim = d.spec.simulation
    reference = reference or sim.reference
    ones = np.ones(batch)
    return Lanes(model=model, params=params, final=reference.final * ones, gain=sim.robot_gain * ones,
                 velocity_damping=sim.true_velocity_damping(d.spec.velocity_damping) * ones,
                 delay=np.full(batch, sim.delay_samples), bias=sim.sensor_bias * ones)


def table2_tissues(count: int, seed: int = 0) -> dict:
    """Hunt-Crossley tissues drawn around the paper's Table 2 means with its spreads (normal,
    kept positive)."""
    rng = np.random.default_rng(seed)
    draw = {"K": (1732.23, 275.82), "lambda": (41891.57, 1314.90), "beta": (1.23, 0.03)}
    return {k: np.abs(rng.normal(m, s, count)) for k, (m, s) in draw.items()}
