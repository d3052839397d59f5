"""The contact life cycle as data (docs/method.md, "The contact life cycle").

With a spec's ``lifecycle`` section the controller has a mode, one of :data:`MODES`, and every
backend runs one sample in this order (the Python reference interprets the model below, the
C-family templates print it):

1. the mode's command: in ``CONTACT`` the designed force law (the step program, its estimate
   updated); in ``APPROACH`` and ``LOST`` the approach drive ``ud`` from the velocity estimate
   (:attr:`LifecycleModel.drive`), the estimate frozen (no windup while out of contact);
2. the safety rules of :mod:`hcsynth.lower.model` on that command, as for any sample (a
   discarded sample returns the last command and keeps the state, the mode and its counter);
3. the velocity estimate advanced with the command returned (:attr:`LifecycleModel.velocity`:
   the axis model xdd = U - Kv xd over one sample, exactly as the design discretizes it); a
   non-finite result is discarded (``NUMERIC``);
4. if the sample stood, the mode's transition (:data:`transitions`): its test on y counts
   consecutive samples; at ``samples`` of them the mode changes (the counter restarts) and an
   ``engage`` transition sets the estimate from y and the command just returned
   (:attr:`LifecycleModel.engage`). Each mode entered sets its bit in ``entered`` (sticky from
   init on).

``init(y0)`` starts in ``CONTACT`` when y0 >= ``contact_force`` (the estimate as without a life
cycle), else in ``APPROACH``; the velocity estimate starts at 0 (the axis at rest).
``engage(y, u_now)`` hands over from an outside controller (a position loop holding the axis
still): the same engage, the velocity estimate 0, the mode ``CONTACT``.

The engage is bumpless: xa0 = y, the other plant states by ``observer.initial_state`` (as init
sets them), the modelled tones zero, the reference filter at y, and the active state
p = (Lr - L w) y - u_now, so that the law with its reference at the measured force returns
u_now: the first command of the force loop continues the one before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..physics.axis import velocity_model
from .program import Assign, Bit, Term, _lin


MODES = (  # each mode a bit of the mode word; CONTACT runs the designed force law, the others the approach drive
    Bit("APPROACH", 1, "out of contact: driven toward the surface at lifecycle.approach_velocity"),
    Bit("CONTACT", 2, "in contact: the designed force loop"),
    Bit("LOST", 4, "contact lost this sample: the estimate frozen, driven as in approach"),
)
MODE = {m.name: m.bit for m in MODES}


@dataclass(frozen=True)
class Transition:
    """From mode ``source`` to ``target`` once ``test`` holds on ``samples`` consecutive standing
    samples (``force_at_least``: y >= level; ``force_below``: y < level; ``always``); ``engage``:
    the estimate is set from y and the command (see the module docstring)."""

    source: str
    target: str
    test: str
    level: float
    samples: int
    engage: bool = False


TRANSITION_TESTS = ("force_at_least", "force_below", "always")


@dataclass(frozen=True)
class LifecycleModel:
    """The life cycle of one lowered controller.

    ``drive`` computes ``ud`` (the approach command) from ``vh`` (the velocity estimate);
    ``velocity`` computes ``vn`` (the next velocity estimate) from ``vh`` and the returned
    command ``u``; ``engage`` computes, from ``y`` and the command ``un``, one value per
    entry of ``engaged`` = ((state name, program variable or "zero"), ...)."""

    modes: tuple[Bit, ...]
    transitions: tuple[Transition, ...]
    drive: tuple[Assign, ...]
    velocity: tuple[Assign, ...]
    engage: tuple[Assign, ...]
    engaged: tuple[tuple[str, str], ...]
    contact_force: float  # init starts in CONTACT at y0 >= it


def transitions(life) -> tuple[Transition, ...]:
    """The transitions of a spec's ``lifecycle``: approach -> contact -> lost -> approach."""
    return (Transition("APPROACH", "CONTACT", "force_at_least", life.contact_force, life.contact_samples, True),
            Transition("CONTACT", "LOST", "force_below", life.loss_force, life.loss_samples),
            Transition("LOST", "APPROACH", "always", 0.0, 1))


def approach_drive(da: float, b: float, ts: float, velocity: float, tau: float) -> tuple[float, float]:
    """(c_v, c_0) of the approach command U = c_v v + c_0: the axis model's velocity reaches
    ``velocity`` with the sampled pole z = exp(-Ts/tau), v(k+1) - v_a = z (v(k) - v_a), exactly
    for v(k+1) = v + ((a - 1) v + b U) (``da`` = a - 1, ``b``: :func:`velocity_model`):
    c_v = ((z - 1) - (a - 1)) / b, c_0 = (1 - z) v_a / b."""
    dz = math.expm1(-ts / tau)
    return (dz - da) / b, -dz * velocity / b


def lifecycle_model(d, weights: tuple[float, ...], program) -> LifecycleModel | None:
    """The life cycle of design ``d`` (None without a ``lifecycle`` section); ``weights`` are the
    plant states' initial weights (xa(0) = w y0) and ``program`` the step's, whose state and
    reference filter the engage sets."""
    life = d.spec.lifecycle
    if life is None:
        return None
    n = d.order
    da, b = velocity_model(d.spec.velocity_damping, d.sample_time)
    cv, c0 = approach_drive(da, b, d.sample_time, life.approach_velocity, life.approach_time_constant)
    L = d.L_aug[0]
    gain_y = d.Lr - sum(float(L[i]) * weights[i] for i in range(n))
    engage = [Assign("g0", (Term(1.0, "y"),))]
    engaged = [("xa0", "g0")]
    for i in range(1, n):
        if weights[i] != 0.0:
            engage.append(Assign(f"g{i}", _lin([(weights[i], "y")])))
            engaged.append((f"xa{i}", f"g{i}"))
        else:
            engaged.append((f"xa{i}", "zero"))
    engage.append(Assign(f"g{n}", _lin([(gain_y, "y"), (-1.0, "un")])))
    engaged.append((f"xa{n}", f"g{n}"))
    engaged += [(name, "zero") for name in program.state[n + 1:]]  # the modelled tones
    for name, how in zip(program.ref_state, program.ref_init):  # the reference filter at y
        engaged.append((name, "y" if how == "start" else "zero"))
    return LifecycleModel(
        modes=MODES, transitions=transitions(life),
        drive=(Assign("ud", _lin([(cv, "vh"), (c0, None)])),),
        velocity=(Assign("dvh", _lin([(da, "vh"), (b, "u")])), Assign("vn", _lin([(1.0, "vh"), (1.0, "dvh")]))),
        engage=tuple(engage), engaged=tuple(engaged), contact_force=life.contact_force)
