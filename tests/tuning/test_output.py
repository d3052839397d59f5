"""hcsynth/tuning/output.py: the tuned spec comments every changed key with its old value, and
marks a key it writes out only to keep what the input implied as kept, not tuned."""

from __future__ import annotations

import numpy as np
import yaml

from hcsynth import load_spec
from hcsynth.tuning import knobs as kn
from hcsynth.tuning.output import _comment_changes
from hcsynth.tuning.search import _changed, _kept

from conftest import EXAMPLES


def test_a_true_delay_pinned_to_keep_the_plant_is_kept_and_the_designed_delay_tuned():
    spec = load_spec(EXAMPLES / "robust-hc-p5.yaml")  # no simulation.delay_samples: the true delay follows the design's
    assert "delay_samples" not in spec.as_mapping()["simulation"]
    ks, _ = kn.knobs(spec, ["delay", "Qp"])
    assert [k.name for k in ks] == ["Qp", "delay_samples"]
    x = kn.read(ks, spec)
    x[0], x[1] = x[0] - 1.0, 3.0
    tuned = kn.apply(ks, spec, x)
    assert tuned.simulation.delay_samples == spec.simulation.delay_samples == 0
    changed, kept = _changed(spec, tuned), _kept(spec, tuned)
    assert set(changed) == {"robot.delay_samples", "observer.Qp"} and kept == ["simulation.delay_samples"]
    assert changed["robot.delay_samples"] == (None, 3)
    assert changed["observer.Qp"][1] == changed["observer.Qp"][0] / 10.0
    text = _comment_changes(yaml.safe_dump(tuned.as_mapping(), sort_keys=False), changed, kept)
    notes = [(ln.split(":")[0].strip(), ln.split("#")[1].strip()) for ln in text.splitlines() if "#" in ln]
    assert notes == [("delay_samples", "tuned; was absent"), ("Qp", f"tuned; was {changed['observer.Qp'][0]:.6g}"),
                     ("delay_samples", "kept; was implied")]  # the robot's designed delay, then the true one
    assert np.isclose(yaml.safe_load(text)["observer"]["Qp"], changed["observer.Qp"][1])
