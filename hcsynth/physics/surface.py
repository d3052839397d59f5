"""The tissue's surface along the robot axis (docs/method.md, "Surface motion and the start").

The axis coordinate x is the robot's position, positive into the tissue, 0 at the surface's
rest position. The surface sits at x_surf(t): the sum of the sinusoids
``a sin(2 pi f t + phase)`` and of a recorded trajectory (t, x) interpolated linearly, held
at its end values outside its time range. Positive x_surf is a surface receding from the
robot (breathing out, a retreat). The tissue's indentation is x - x_surf(t) and its rate
xd - x_surf'(t); the force is the law's at that indentation, 0 where it is not positive (it
never pulls). Defined once here; the scalar loop, the batch, the C engine and the firmware
loop all read the surface from :meth:`Surface.at` at the sample instants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Wave:
    amplitude: float  # [m]
    frequency: float  # [Hz]
    phase: float = 0.0  # [rad]


@dataclass(frozen=True)
class Surface:
    motion: tuple[Wave, ...] = ()
    file: str | None = None  # as written in the spec (a CSV beside it, columns t,x in s and m)
    t: tuple[float, ...] = ()  # the file's samples, increasing [s]
    x: tuple[float, ...] = ()  # [m]

    @property
    def moving(self) -> bool:
        return bool(self.motion) or bool(self.t)

    def at(self, t) -> tuple[np.ndarray, np.ndarray]:
        """(x_surf [m], x_surf' [m/s]) at the times ``t`` [s] (arrays of t's shape)."""
        t = np.asarray(t, dtype=float)
        xs = np.zeros(t.shape)
        vs = np.zeros(t.shape)
        for w in self.motion:
            arg = 2.0 * math.pi * w.frequency * t + w.phase
            xs = xs + w.amplitude * np.sin(arg)
            vs = vs + (2.0 * math.pi * w.frequency * w.amplitude) * np.cos(arg)
        if self.t:
            tk, xk = np.asarray(self.t), np.asarray(self.x)
            xs = xs + np.interp(t, tk, xk)
            if len(tk) > 1:  # the slope of the segment t lies in (the later one at a knot), 0 outside
                seg = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, len(tk) - 2)
                slope = (xk[seg + 1] - xk[seg]) / (tk[seg + 1] - tk[seg])
                vs = vs + np.where((t >= tk[0]) & (t < tk[-1]), slope, 0.0)
        return xs, vs

    def samples(self, steps: int, ts: float) -> tuple[np.ndarray, np.ndarray]:
        """The surface at the sample instants k ts, k = 0 .. steps - 1."""
        return self.at(np.arange(steps) * ts)

    def as_data(self) -> dict:
        out: dict = {}
        if self.motion:
            out["motion"] = [{"amplitude": w.amplitude, "frequency": w.frequency, "phase": w.phase}
                             for w in self.motion]
        if self.file is not None:
            out["file"] = self.file
        return out


STILL = Surface()


def start_offsets(sim) -> tuple[float, float]:
    """What the start adds to the rest state's (x, xd): the surface's position and velocity at
    t = 0 (``start: contact``: the robot rides on it), or the surface's position less ``gap`` and
    no velocity (``start: free``)."""
    x0, v0 = (float(v) for v in sim.surface.at(0.0))
    return (x0, v0) if sim.start == "contact" else (x0 - sim.gap, 0.0)
