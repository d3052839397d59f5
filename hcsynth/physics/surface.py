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

    def at(self, t, frequency_scale=None, amplitude_scale=None) -> tuple[np.ndarray, np.ndarray]:
        """(x_surf [m], x_surf' [m/s]) at the times ``t`` [s] (arrays of t's shape). With
        ``frequency_scale`` and ``amplitude_scale`` (arrays, one per loop: a robustness run's draws of
        ``uncertainty.surface``) every sinusoid's frequency and amplitude are scaled by them and the
        arrays have the shape t.shape + (loops,) (the recorded trajectory is not scaled)."""
        t = np.asarray(t, dtype=float)
        if frequency_scale is not None:
            fs = np.asarray(frequency_scale, dtype=float)
            a_s = np.asarray(amplitude_scale, dtype=float)
            t = t[..., None]
        else:
            fs = a_s = 1.0
        xs = np.zeros(np.broadcast(t, fs).shape)
        vs = np.zeros(xs.shape)
        for w in self.motion:
            f = w.frequency * fs
            a = w.amplitude * a_s
            arg = 2.0 * math.pi * f * t + w.phase
            xs = xs + a * np.sin(arg)
            vs = vs + (2.0 * math.pi * f * a) * np.cos(arg)
        if self.t:
            tk, xk = np.asarray(self.t), np.asarray(self.x)
            xs = xs + np.interp(t, tk, xk)
            if len(tk) > 1:  # the slope of the segment t lies in (the later one at a knot), 0 outside
                seg = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, len(tk) - 2)
                slope = (xk[seg + 1] - xk[seg]) / (tk[seg + 1] - tk[seg])
                vs = vs + np.where((t >= tk[0]) & (t < tk[-1]), slope, 0.0)
        return xs, vs

    def samples(self, steps: int, ts: float, frequency_scale=None, amplitude_scale=None) -> tuple[np.ndarray, np.ndarray]:
        """The surface at the sample instants k ts, k = 0 .. steps - 1 (with scales: (steps, loops))."""
        return self.at(np.arange(steps) * ts, frequency_scale, amplitude_scale)

    def as_data(self) -> dict:
        out: dict = {}
        if self.motion:
            out["motion"] = [{"amplitude": w.amplitude, "frequency": w.frequency, "phase": w.phase}
                             for w in self.motion]
        if self.file is not None:
            out["file"] = self.file
        return out


STILL = Surface()


def start_offsets(sim, x0=None, v0=None):
    """What the start adds to the rest state's (x, xd): the surface's position and velocity at
    t = 0 (``start: contact``: the robot rides on it), or the surface's position less ``gap`` and
    no velocity (``start: free``). ``x0``, ``v0``: the surface at t = 0 when the caller has it
    (arrays: each loop its own surface); default the spec's."""
    if x0 is None:
        x0, v0 = (float(v) for v in sim.surface.at(0.0))
    return (x0, v0) if sim.start == "contact" else (x0 - sim.gap, 0.0 * v0)
