"""hcsynth/sim/metrics.py: rise time, overshoot and the other step metrics."""

import math
import numpy as np
import pytest

from hcsynth import metrics
from hcsynth.spec import Reference

from conftest import EXAMPLES


def test_metrics_on_a_known_trajectory():
    """A first-order response F = 1 + 4 (1 - e^{-t/tau}) after the step: rise time tau ln 9."""
    from hcsynth.sim.simulate import Trajectory

    ts, tau = 1e-4, 0.2
    t = np.arange(0, 3, ts)
    r = np.where(t >= 0.5, 5.0, 1.0)
    F = np.where(t >= 0.5, 1.0 + 4.0 * (1 - np.exp(-(t - 0.5) / tau)), 1.0)
    z = np.zeros_like(t)
    m = metrics(Trajectory(t, r, F, F, z, z, z, 0), Reference(1.0, 5.0, 0.5))
    assert m["rise_time_s"] == pytest.approx(tau * math.log(9), abs=2 * ts)
    assert m["overshoot_n"] == 0.0
    assert m["mfe_n"] == pytest.approx(np.mean(np.abs(F - r)))
    assert m["peak_n"] == pytest.approx(F.max())


def test_a_zero_step_counts_no_rounding_level_overshoot(tmp_path):
    import yaml

    from hcsynth import load_spec, robustness

    data = yaml.safe_load((EXAMPLES / "robust-hc-p5.yaml").read_text())
    data["uncertainty"]["reference"]["final"] = data["simulation"]["reference"]["initial"]
    data["uncertainty"]["robot"]["delay_samples"] = 0
    p = tmp_path / "flat.yaml"
    p.write_text(yaml.safe_dump(data))
    s = robustness(load_spec(p), samples=8, engine="c").summary
    assert s["p_overshoot"] == 0.0
