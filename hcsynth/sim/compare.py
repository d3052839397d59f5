"""Several designs side by side: metrics and margins per spec (the paper's Sec. 5.2)."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

from ..control.design import Design, design
from ..analysis.schedule import frozen_points
from ..control.margins import rank
from ..numerics import finite_or_none
from .metrics import metrics
from .simulate import Trajectory, simulate
from ..spec import load_spec

COLUMNS = ("name", "model", "poles", "tissue", "force_n", "sample_time_s", "delay_samples", "true_delay_samples",
           "rise_time_s", "overshoot_n", "mfe_n", "std_n", "gain_margin_db", "phase_margin_deg", "disk_alpha")


@dataclass(frozen=True)
class Worst:
    """The worst frozen-point margins of a scheduled controller."""

    gain_margin_db: float
    phase_margin_deg: float
    stable: bool
    spectral_radius: float
    disk_alpha: float = math.nan


@dataclass(frozen=True)
class Row:
    file: str
    design: Design
    trajectory: Trajectory
    metrics: dict

    @property
    def margins(self):
        """The margins of the loop the simulation runs, with the true delay; for a scheduled
        controller the worst frozen-point margins over its grid (each at its own force)."""
        d = self.design
        if d.scheduled:
            pts = frozen_points(d)
            stable = all(p.margins.stable for p in pts)
            return Worst(gain_margin_db=min(rank(p.margins, "gain_margin_db") for p in pts) if stable else math.nan,
                         phase_margin_deg=min(rank(p.margins, "phase_margin_deg") for p in pts) if stable else math.nan,
                         stable=stable, spectral_radius=max(p.margins.spectral_radius for p in pts),
                         disk_alpha=min(p.margins.disk.alpha for p in pts) if stable else math.nan)
        return d.margins if d.true_delay == d.delay else d.margins_with_delay(d.true_delay)

    @property
    def force_text(self) -> str:
        """F_d, or the range a scheduled controller covers."""
        s = self.design.spec
        return f"{s.schedule[0]:g}-{s.schedule[-1]:g}" if s.schedule else f"{s.force:g}"

    @property
    def pole_group(self) -> float:
        """The slowest pole's magnitude [rad/s]: the paper's "p"."""
        return min(abs(p) for p in self.design.poles_s)

    def as_dict(self) -> dict:
        d, mg = self.design, self.margins
        return {
            "file": self.file, "name": d.spec.name, "model": d.spec.contact.model,
            "tissue": d.spec.simulation.tissue.model,
            "poles": [[p.real, p.imag] for p in d.poles_s],
            "force_n": d.spec.force, "sample_time_s": d.sample_time,
            "delay_samples": d.delay, "true_delay_samples": d.true_delay,
            **self.metrics,
            "gain_margin_db": finite_or_none(mg.gain_margin_db), "phase_margin_deg": finite_or_none(mg.phase_margin_deg),
            "disk_alpha": finite_or_none(_disk(mg)),
            "linear_stable": bool(mg.stable), "spectral_radius": float(mg.spectral_radius),
            "schedule_n": list(d.spec.schedule) or None,
        }


def _disk(mg) -> float:
    """The balanced disk margin's alpha of a loop's margins (a scheduled controller's: the worst
    frozen point's); NaN for an unstable loop."""
    if isinstance(mg, Worst):
        return mg.disk_alpha
    return mg.disk.alpha if mg.disk is not None else math.nan


def compare(paths, progress=None) -> list[Row]:
    """Design and simulate every spec (each against its own ``simulation`` block)."""
    rows = []
    for k, path in enumerate(paths, 1):
        if progress:
            progress(f"[{k}/{len(paths)}] {os.path.basename(str(path))}")
        d = design(load_spec(path))
        tr = simulate(d)
        rows.append(Row(file=str(path), design=d, trajectory=tr, metrics=metrics(tr, d.spec.simulation.reference)))
    return rows


def table(rows: list[Row]) -> str:
    """An aligned terminal table."""
    head = ["spec", "model", "tissue", "F_d [N]", "Ts [ms]", "poles [rad/s]", "delay", "rise [s]", "overshoot [N]", "MFE [N]", "STD [N]", "GM [dB]",
            "PM [deg]", "disk alpha"]

    def num(v, fmt):
        return "-" if v is None or not math.isfinite(v) else format(v, fmt)

    body = []
    for r in rows:
        d, m, mg = r.design, r.metrics, r.margins
        poles = ", ".join(f"{p.real:g}" if p.imag == 0 else f"{p.real:g}{p.imag:+g}j" for p in d.poles_s)
        body.append([d.spec.name, d.spec.contact.model, d.spec.simulation.tissue.model, r.force_text,
                     f"{d.sample_time * 1e3:g}", poles, f"{d.delay}/{d.true_delay}", num(m["rise_time_s"], ".4f"),
                     num(m["overshoot_n"], ".4f"), num(m["mfe_n"], ".4f"), num(m["std_n"], ".4f"),
                     *((num(mg.gain_margin_db, ".2f"), num(mg.phase_margin_deg, ".2f"), num(_disk(mg), ".3f"))
                       if mg.stable else ("unstable", f"r={mg.spectral_radius:.4g}", "-"))])
    widths = [max(len(x[i]) for x in [head] + body) for i in range(len(head))]
    left = {0, 1, 2, 5, 6}

    def line(cells):
        return "  ".join(c.ljust(w) if i in left else c.rjust(w) for i, (c, w) in enumerate(zip(cells, widths)))

    return "\n".join([line(head), line(["-" * w for w in widths])] + [line(b) for b in body])


def csv_text(rows: list[Row]) -> str:
    out = [",".join(COLUMNS)]
    for r in rows:
        d = r.as_dict()
        poles = " ".join(f"{re:g}{im:+g}j" if im else f"{re:g}" for re, im in d["poles"])
        vals = [d["name"], d["model"], poles, d["tissue"]] + ["" if d[c] is None else repr(d[c]) for c in COLUMNS[4:]]
        out.append(",".join(vals))
    return "\n".join(out) + "\n"
