"""What a gain-scheduled controller is at a frozen scheduling variable, and its margins over
the force range (docs/method.md, "Gain scheduling").

The controller at a frozen scheduling variable s is the lowered program with its
coefficients interpolated at s (the rule of :class:`hcsynth.lower.program.Schedule`, in
double). It is linear: its state-space form is read off the program by evaluating it on
unit inputs, state z = [xa; u] (the estimate and the last command), z(k) = A z(k-1) + B y(k),
u(k) the last component of z(k): in the loop's compensator form M = A, K = B,
[L 1] = -[0 ... 0 1]. At a grid force it is that force's design, exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..backends.python import PythonController, compile_program, evaluate
from ..control import margins as margins_mod
from ..control.plant import continuous_plant, discretize
from ..lower.model import lower
from ..physics.linearize import linearize
from . import cached

FINE = 8  # frozen points inside each interval of the grid
POINTS = 2000  # frequency grid of the frozen points' margins (crossovers refined by bisection, as robustness's)
COARSE_PM_DEG = 10.0  # a dip inside an interval deeper than this below its ends: too coarse
COARSE_GM_DB = 3.0


def _double_model(d):
    """The design lowered to double, once per design."""
    return cached(d, "double_model", lambda: lower(d, "double"))


def program_compensator(prog, coeffs: dict, const) -> list:
    """The columns of the program's loop map with its scheduled coefficients set to ``coeffs``:
    the next state and the command for each unit input among xa..., u, y (r and the reference
    filter at 0: they sit outside the loop), as a list of columns. ``const`` lifts the inputs' 0
    and 1 into the arithmetic the coefficients are in (float, or exact polynomials)."""
    code = compile_program(prog.assigns, float)
    inputs = list(prog.state) + ["u", "y"]
    cols = []
    for j in range(len(inputs)):
        env = dict(coeffs)
        env.update({name: const(int(i == j)) for i, name in enumerate(inputs)})
        env["r"] = const(0)
        env.update({name: const(0) for name in prog.ref_state})  # the reference path is outside the loop
        evaluate(code, env)
        cols.append([env[k] for k in prog.next_state] + [env[prog.command]])
    return cols


def split_compensator(T: np.ndarray, zero, minus_one):
    """(M, K, [L 1]) from the columns' matrix T (..., m + 1, m + 2), stacked or not: the state u
    (the last applied command) closes the loop through La = [0 ... 0 -1]."""
    m = T.shape[-2] - 1
    La = np.empty(T.shape[:-2] + (1, m + 1), dtype=T.dtype)
    La[...] = zero
    La[..., 0, m] = minus_one
    return T[..., :m + 1], T[..., m + 1:], La


def frozen_compensators(d, forces) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, K, [L 1]) stacked (N, ...) of the scheduled controller frozen at each scheduling
    variable of ``forces`` (N,): the program run once on arrays, lane by lane the arithmetic of
    one frozen point (the Python backend's batch is its scalar run, bit for bit)."""
    model = _double_model(d)
    f = np.asarray(forces, dtype=np.float64).reshape(-1)
    n = len(f)
    coeffs = PythonController(model, batch=n).scheduled_coefficients(f)
    cols = program_compensator(model.program, {k: np.asarray(v, dtype=np.float64) for k, v in coeffs.items()},
                               lambda v: np.full(n, float(v)))
    T = np.moveaxis(np.array(cols, dtype=np.float64), -1, 0).transpose(0, 2, 1)  # (N, m + 1, m + 2)
    return split_compensator(T, 0.0, -1.0)


def frozen_compensator(d, force: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, K, [L 1]) of the scheduled controller frozen at scheduling variable ``force``."""
    M, K, La = frozen_compensators(d, [force])
    return M[0], K[0], La[0]


def frozen_loop(d, force: float, delay: int = 0, plant=None) -> margins_mod.Loop:
    """The loop broken at the plant input: the controller frozen at ``force`` on ``plant``
    (default: the design law linearized at ``force``, without its delay buffer) with
    ``delay`` samples of loop delay."""
    if plant is None:
        lin = linearize(d.spec.contact, force)
        plant = discretize(continuous_plant(lin, d.spec.velocity_damping), d.sample_time)
    M, K, La = frozen_compensator(d, force)
    return margins_mod.Loop(M=M, K=K, La=La, Phi=plant.Phi, Gamma=plant.Gamma, C=plant.C, ts=d.sample_time,
                            delay=delay, Phi_minus_I=plant.Phi_minus_I)


@dataclass(frozen=True)
class Frozen:
    force_n: float
    margins: margins_mod.Margins
    on_grid: bool


def frozen_points(d, delay: int | None = None) -> list[Frozen]:
    """The frozen-point margins over the grid (``FINE`` points inside each interval) with
    ``delay`` samples of true loop delay (default: simulation.delay_samples), once per design
    and delay."""
    delay = d.true_delay if delay is None else delay
    return cached(d, f"frozen_points/{delay}", lambda: _frozen_points(d, delay))


def _frozen_points(d, delay: int) -> list[Frozen]:
    """Every frozen point's loop analysed in one batch (a compensator per loop): the same
    margins as each loop alone."""
    grid = [g.spec.force for g in d.schedule]
    points = []
    for i, f in enumerate(grid):
        points.append((f, True))
        if i + 1 < len(grid):
            points.extend((f + (grid[i + 1] - f) * k / (FINE + 1), False) for k in range(1, FINE + 1))
    loops = [frozen_loop(d, f, delay) for f, _ in points]
    batch = margins_mod.Loops(M=np.stack([lp.M for lp in loops]), K=np.stack([lp.K for lp in loops]),
                              La=np.stack([lp.La for lp in loops]), Phi=np.stack([lp.Phi for lp in loops]),
                              Gamma=np.stack([lp.Gamma[:, 0] for lp in loops]), C=loops[0].C[0], ts=d.sample_time,
                              gain=np.ones(len(loops)), delay=np.full(len(loops), delay, dtype=int),
                              D=np.stack([lp.Phi_minus_I for lp in loops]))
    return [Frozen(f, m, on) for (f, on), m in zip(points, margins_mod.margins_batch(batch, points=POINTS))]


def coarse_intervals(points: list[Frozen]) -> list[dict]:
    """Intervals whose inside dips below the smaller end margin by more than COARSE_PM_DEG or
    COARSE_GM_DB: each with the force where it dips most (the point to add)."""
    out = []
    ends = [i for i, p in enumerate(points) if p.on_grid]
    for a, b in zip(ends, ends[1:]):
        inside = points[a + 1:b]
        for key, limit, unit in (("phase_margin_deg", COARSE_PM_DEG, "deg"), ("gain_margin_db", COARSE_GM_DB, "dB")):
            low_end = min(margins_mod.rank(points[a].margins, key), margins_mod.rank(points[b].margins, key))
            worst = min(inside, key=lambda p: margins_mod.rank(p.margins, key))
            dip = low_end - margins_mod.rank(worst.margins, key)
            if math.isfinite(low_end) and dip > limit:  # (an unstable point is reported as unstable)
                out.append({"from_n": points[a].force_n, "to_n": points[b].force_n, "margin": key,
                            "dip": float(dip), "unit": unit, "suggest_n": float(f"{worst.force_n:.3g}")})
    return out
