"""Closed loop against a nonlinear tissue, and the metrics of method.md sec. 7.

The robot axis xdd = U - Kv xd is integrated exactly over each sample with U held
(ZOH); a Kelvin-Boltzmann (or Maxwell) tissue's force state is integrated exactly
with it, since both are linear over a sample. The controller runs at the sample
instants on y = F (+ optional Gaussian noise). A tissue never pulls:
F = max(0, law), and F = 0 for x <= 0 (x^beta is never evaluated at x < 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .contact import equilibrium, law
from .plant import expm
from .spec import Contact, Reference
from .step import ReferenceController


class Tissue:
    """A simulated tissue on a robot axis with velocity damping ``kv``.

    State: indentation x, rate xd, and for the laws with dF/dt (Kelvin-Boltzmann,
    Maxwell) the law's force state.
    """

    def __init__(self, contact: Contact, kv: float, sample_time: float):
        self.contact = contact
        self.law = law(contact)
        lag = self.law.lag
        # exact transition of d/dt [x, xd, (Fs), U] over one sample, U constant
        if lag:
            p = contact.params
            k = p.get("K", 0.0)
            eta = p["eta"] if contact.model == "kelvin_boltzmann" else p["b"]
            A = np.array([[0, 1, 0, 0], [0, -kv, 0, 1], [k / lag, eta / lag, -1 / lag, 0], [0, 0, 0, 0]], float)
        else:
            A = np.array([[0, 1, 0], [0, -kv, 1], [0, 0, 0]], float)
        E = np.array(expm(A * sample_time))
        self._E = E[:-1, :-1]
        self._Eu = E[:-1, -1]
        self._rhs = self.law.rhs

    def rest_state(self, force: float) -> np.ndarray:
        """At rest, at the indentation where the tissue pushes with ``force``."""
        x0 = equilibrium(self.law, force, field="simulation.reference.initial")
        return np.array([x0, 0.0, force]) if self.law.lag else np.array([x0, 0.0])

    def force(self, s: np.ndarray) -> float:
        x, xd = s[0], s[1]
        if x <= 0.0:
            return 0.0
        f = s[2] if self.law.lag else float(self._rhs(x, xd))
        return f if f > 0.0 else 0.0

    def advance(self, s: np.ndarray, U: float) -> np.ndarray:
        return self._E @ s + self._Eu * U


@dataclass(frozen=True)
class Trajectory:
    t: np.ndarray
    r: np.ndarray
    F: np.ndarray  # true contact force [N]
    y: np.ndarray  # measured force (F + noise) [N]
    u: np.ndarray  # applied command U [m/s^2]
    p: np.ndarray  # active state estimate
    x: np.ndarray  # indentation [m]
    faults: int


def simulate(d, tissue: Contact | None = None, reference: Reference | None = None, duration: float | None = None,
             noise_std: float | None = None, seed: int | None = None, precision: str | None = None,
             controller=None) -> Trajectory:
    """Run the design's controller against a tissue.

    Every argument defaults to the spec's ``simulation`` block. The tissue starts at
    rest at its equilibrium for the initial reference. ``controller`` (default: the
    Python reference step in ``precision``) is anything with ``init(y0)``,
    ``step(y, r)``, ``active_state`` and ``faults``, e.g. a compiled controller.
    """
    sim = d.spec.simulation
    tissue = tissue or sim.tissue
    reference = reference or sim.reference
    duration = sim.duration if duration is None else duration
    noise_std = sim.noise_std if noise_std is None else noise_std
    seed = sim.seed if seed is None else seed
    ts = d.sample_time
    n = int(round(duration / ts))
    plant = Tissue(tissue, d.spec.velocity_damping, ts)
    rng = np.random.default_rng(seed)
    noise = noise_std * rng.standard_normal(n) if noise_std > 0 else np.zeros(n)
    ctrl = controller if controller is not None else ReferenceController(d, precision)
    t = np.arange(n) * ts
    r = np.where(t >= reference.step_time, reference.final, reference.initial)
    F = np.empty(n)
    y = np.empty(n)
    u = np.empty(n)
    p = np.empty(n)
    x = np.empty(n)
    s = plant.rest_state(reference.initial)
    for k in range(n):
        F[k] = plant.force(s)
        y[k] = F[k] + noise[k]
        x[k] = s[0]
        if k == 0:
            ctrl.init(y[0])
        u[k] = ctrl.step(y[k], r[k])
        p[k] = ctrl.active_state
        s = plant.advance(s, float(u[k]))
    return Trajectory(t=t, r=r, F=F, y=y, u=u, p=p, x=x, faults=ctrl.faults)


def metrics(tr: Trajectory, reference: Reference) -> dict:
    """Rise time (10-90 % of the step), overshoot, MFE, STD, peak, final error (sec. 7)."""
    after = tr.t >= reference.step_time
    lo, hi = reference.initial, reference.final
    up = hi >= lo
    F_after, t_after = tr.F[after], tr.t[after]
    level10 = lo + 0.1 * (hi - lo)
    level90 = lo + 0.9 * (hi - lo)

    def first(level: float):
        hit = np.nonzero(F_after >= level if up else F_after <= level)[0]
        return None if len(hit) == 0 else float(t_after[hit[0]])

    t10, t90 = first(level10), first(level90)
    rise = None if t10 is None or t90 is None else t90 - t10
    over = (F_after.max() - hi) if up else (hi - F_after.min())
    err = tr.F - tr.r
    return {
        "rise_time_s": rise,
        "overshoot_n": float(max(0.0, over)),
        "mfe_n": float(np.mean(np.abs(err))),
        "std_n": float(np.std(err)),
        "peak_n": float(tr.F.max()),
        "final_error_n": float(err[-1]),
    }
