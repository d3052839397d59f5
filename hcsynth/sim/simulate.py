"""One closed loop against a nonlinear tissue (docs/method.md, "Simulation and metrics").

The robot axis xdd = U - Kv xd (and a lag law's force state) advances exactly over
each sample with U held (:func:`hcsynth.physics.axis.transition`); the tissue pushes
with :func:`hcsynth.physics.laws.tissue_force`; the controller runs at the sample
instants on y = F (+ optional Gaussian noise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..backends.python import PythonController
from ..errors import DesignError
from ..lower.model import lower
from ..physics.axis import advance, strain_input, surface_input, transition
from ..physics.equilibrium import EquilibriumError, equilibrium
from ..physics.laws import Contact, tissue_force
from ..physics.surface import start_offsets
from ..rng import sensor_noise
from ..spec import Reference


class Tissue:
    """A simulated tissue on the robot axis: state [x, xd] (plus the lag law's force)."""

    def __init__(self, contact: Contact, velocity_damping: float, sample_time: float):
        self.contact = contact
        self._E, self._e = transition(contact, velocity_damping, sample_time)
        self._strain = strain_input(contact, sample_time)
        self._surface = surface_input(contact, sample_time)

    def rest_state(self, force: float, source: str = "<spec>") -> np.ndarray:
        """At rest, at the indentation where the tissue pushes with ``force``."""
        try:
            x0 = equilibrium(self.contact, force)
        except EquilibriumError as e:
            raise DesignError(source, "simulation.reference.initial", str(e)) from None
        return np.array([x0, 0.0, force]) if self.contact.lag else np.array([x0, 0.0])

    def start_state(self, sim, source: str = "<spec>") -> np.ndarray:
        """The state at t = 0 of the spec's simulation block: ``start: contact`` at rest on the
        surface (its equilibrium indentation for the initial reference, moving with the surface);
        ``start: free`` at rest ``gap`` before it (:func:`start_offsets`)."""
        s = self.rest_state(sim.reference.initial, source) if sim.start == "contact" else np.zeros(2)
        dx, dv = start_offsets(sim)
        s[0] = s[0] + dx
        s[1] = s[1] + dv
        return s

    def force(self, s: np.ndarray, x_surf: float = 0.0, v_surf: float = 0.0) -> float:
        """The force at state ``s`` against the surface at ``x_surf`` moving at ``v_surf``."""
        # evaluated on one-element arrays: numpy's array arithmetic (its vectorized pow), as
        # the batch evaluates every loop, so a batch lane and this loop agree to the bit
        one = s[:, None]
        return float(tissue_force(self.contact, one[0] - x_surf, one[1] - v_surf,
                                  one[2] if self.contact.lag else None)[0])

    def advance(self, s: np.ndarray, U: float, surface: tuple | None = None) -> np.ndarray:
        """One sample on; ``surface`` = (x_surf(k), x_surf(k+1)) of a moving surface (a lag law's
        force state follows the indentation)."""
        moving = None if surface is None or not self.contact.lag else (*surface, self._surface)
        if self._strain is None:
            return np.array(advance(self._E, self._e, s, U, surface=moving))
        # one-element arrays, as for the force: the strain's pow is numpy's vectorized one
        return np.concatenate(advance(self._E, self._e, list(s[:, None]), U, self._strain, moving))


@dataclass(frozen=True)
class Trajectory:
    t: np.ndarray  # [s]
    r: np.ndarray  # reference [N]
    F: np.ndarray  # true contact force [N]
    y: np.ndarray  # measured force (F + noise) [N]
    u: np.ndarray  # applied command U [m/s^2]
    p: np.ndarray  # active state estimate [m/s^2]
    x: np.ndarray  # indentation [m]
    faults: int
    rf: np.ndarray | None = None  # the filtered reference the law tracks [N] (design.reference_filter), else None
    surface: np.ndarray | None = None  # the surface position x_surf [m] (simulation.surface moving), else None
    mode: np.ndarray | None = None  # the controller's mode bit after each sample (lifecycle), else None


def simulate(d, tissue: Contact | None = None, reference: Reference | None = None, duration: float | None = None,
             noise_std: float | None = None, seed: int | None = None, precision: str | None = None,
             controller=None, delay_samples: int | None = None, robot_gain: float | None = None,
             velocity_damping: float | None = None, sensor_bias: float | None = None) -> Trajectory:
    """Run the design's controller against a tissue.

    Parameters
    ----------
    d : Design
    tissue, reference, duration, noise_std, seed, delay_samples, robot_gain, velocity_damping, sensor_bias
        Default to the spec's ``simulation`` block (the true tissue, robot and sensor).
        The tissue starts at rest at its equilibrium for the initial reference; the
        plant receives ``robot_gain`` times the command applied ``delay_samples`` samples
        earlier; the controller measures F + sensor_bias + noise.
    precision : "double" or "float", optional
        Of the Python reference controller (default: ``codegen.precision``).
    controller : optional
        Anything with ``init(y0)``, ``step(y, r)``, ``active_state`` and ``faults``,
        e.g. a compiled controller (:class:`hcsynth.backends.build.CompiledController`).

    Returns
    -------
    Trajectory

    Examples
    --------
    >>> from hcsynth import design, load_spec, simulate, metrics
    >>> d = design(load_spec("examples/paper-hc-p5.yaml"))
    >>> tr = simulate(d)
    >>> round(metrics(tr, d.spec.simulation.reference)["mfe_n"], 4)
    0.2069
    """
    sim = d.spec.simulation
    given = {k: v for k, v in (("tissue", tissue), ("reference", reference), ("duration", duration),
                                ("noise_std", noise_std), ("seed", seed), ("delay_samples", delay_samples),
                                ("robot_gain", robot_gain), ("velocity_damping", velocity_damping),
                                ("sensor_bias", sensor_bias)) if v is not None}
    if given:  # validated as the spec's own simulation block would be (the error names the field)
        sim = d.spec.replace(simulation=given).simulation
    tissue, reference, duration, noise_std, seed = sim.tissue, sim.reference, sim.duration, sim.noise_std, sim.seed
    delay, gain, bias = sim.delay_samples, sim.robot_gain, sim.sensor_bias
    kv = sim.true_velocity_damping(d.spec.velocity_damping)
    ts = d.sample_time
    n = int(round(duration / ts))
    plant = Tissue(tissue, kv, ts)
    with np.errstate(over="ignore"):  # a noise of 1e308 N saturates to inf: the controller discards such samples
        noise = noise_std * sensor_noise(seed, np.arange(n)) if noise_std > 0 else np.zeros(n)
    ctrl = controller if controller is not None else PythonController(lower(d, precision))
    t = np.arange(n) * ts
    r = np.where(t >= reference.step_time, reference.final, reference.initial)
    F, y, u, p, x = (np.empty(n) for _ in range(5))
    reports = getattr(type(ctrl), "filtered_reference", None) is not None  # the Python controller does
    rf = np.empty(n) if d.reference_filter and reports else None
    mode = np.empty(n, dtype=np.int64) if d.spec.lifecycle is not None else None
    s = plant.start_state(sim, d.spec.source)
    xs, vs = sim.surface.samples(n + 1, ts)  # and at the end of the last sample (a lag law's force state)
    moving = sim.surface.moving
    rows = delay + 1
    history = [0.0] * rows  # the commands applied, newest at k % rows
    with np.errstate(over="ignore", invalid="ignore"):  # a diverging loop overflows: the safety summary says so
        for k in range(n):
            F[k] = plant.force(s, xs[k], vs[k])
            y[k] = F[k] + bias + noise[k]
            x[k] = s[0]
            if k == 0:
                ctrl.init(y[0])
            u[k] = ctrl.step(y[k], r[k])
            p[k] = ctrl.active_state
            if rf is not None:
                rf[k] = ctrl.filtered_reference
            if mode is not None:
                mode[k] = ctrl.mode
            history[k % rows] = float(u[k])
            s = plant.advance(s, gain * history[(k - delay) % rows], (xs[k], xs[k + 1]) if moving else None)
    return Trajectory(t=t, r=r, F=F, y=y, u=u, p=p, x=x, faults=int(ctrl.faults), rf=rf,
                      surface=xs[:n] if sim.surface.moving else None, mode=mode)
