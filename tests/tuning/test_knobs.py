"""hcsynth/tuning/knobs.py: each knob reads its coordinates off a spec and writes them back,
the design tissue as the uncertainty's own quantile."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats

from hcsynth import SpecError, load_spec
from hcsynth.tuning import knobs as kn

from conftest import EXAMPLES


ROBUST = EXAMPLES / "robust-hc-p5.yaml"


def test_reading_and_writing_back_leaves_the_spec_as_it_was():
    for path, poles in ((ROBUST, None), (ROBUST, ["-4+3j", "-4-3j"]), (EXAMPLES / "paper-kb-p5.yaml", None)):
        spec = load_spec(path)
        if poles:
            spec = spec.replace(poles=poles)
        ks, _ = kn.knobs(spec, ["poles", "Qx", "Qp", "R"])
        back = kn.apply(ks, spec, kn.read(ks, spec))
        assert np.allclose(np.array(back.poles), np.array(spec.poles), rtol=1e-12)
        for w in ("Qx", "Qp", "R"):
            assert getattr(back.observer, w) == pytest.approx(getattr(spec.observer, w), rel=1e-12)


def test_a_pole_pair_moves_in_log_magnitude_and_angle_and_stays_a_conjugate_pair():
    spec = load_spec(ROBUST).replace(poles=["-4+3j", "-4-3j"])
    ks, _ = kn.knobs(spec, ["poles"])
    assert ks[0].names == ("pole1.log_magnitude", "pole1.angle_rad")
    x = kn.read(ks, spec)
    assert x == pytest.approx([math.log(5.0), math.atan2(3.0, -4.0)])
    moved = kn.apply(ks, spec, np.array([math.log(10.0), 3 * math.pi / 4]))
    p = sorted(moved.poles, key=lambda z: z.imag)
    assert p[1] == pytest.approx(10 * complex(math.cos(3 * math.pi / 4), math.sin(3 * math.pi / 4)))
    assert p[0] == pytest.approx(p[1].conjugate())


def test_the_design_tissue_is_a_quantile_of_the_uncertainty():
    """At quantile q every uncertain parameter is its distribution's own q-quantile (scipy)."""
    spec = load_spec(ROBUST)
    ks, left = kn.knobs(spec, ["tissue"])
    assert not left and ks[0].names == ("tissue.quantile",)
    for q in (0.1, 0.5, 0.9):
        c = kn.apply(ks, spec, np.array([q])).contact
        for name, dist in spec.uncertainty.tissue.items():
            assert c.params[name] == pytest.approx(scipy.stats.norm.ppf(q, dist.a, dist.b), rel=1e-9)


def test_what_is_not_offered_is_said_and_unknown_knobs_are_refused():
    spec = load_spec(EXAMPLES / "paper-kb-p5.yaml")  # no uncertainty block: no design tissue to draw
    ks, left = kn.knobs(spec.replace(uncertainty={"tissue": {"model": "hunt_crossley", "K": 2000.0, "lambda": 40000.0,
                                                             "beta": 1.23}, "samples": 10}))
    assert [k.name for k in ks] == ["poles", "Qx", "Qp", "R", "reference_filter"]
    assert [w.partition(":")[0] for w in left] == ["tissue", "delay", "delay_poles", "schedule", "schedule_on"]
    assert "hunt_crossley" in left[0] and "no delay" in left[1] and "does not vary" in left[3]
    with pytest.raises(SpecError, match="--free"):
        kn.knobs(spec, ["gains"])


def test_the_discrete_knobs_read_the_spec_as_their_first_level_and_write_what_they_say():
    """Designed delay 0..the largest drawn (the true delay pinned where the spec derived it), a
    schedule off or geometric over the set-points and the design force, its variable (cleared
    with the schedule), the reference filter."""
    spec = load_spec(ROBUST)
    ks, left = kn.knobs(spec, ["delay", "schedule", "schedule_on", "reference_filter"])
    assert not left and all(k.discrete for k in ks)
    delay, sched, on, rf = ks
    assert delay.levels == (0, 1, 2, 3, 4, 5) and rf.levels == ("none", "plant_zero")
    assert sched.levels[0] == () and on.levels == ("estimate", "reference")
    assert kn.read(ks, spec).tolist() == [0.0, 0.0, 0.0, 0.0]
    back = kn.apply(ks, spec, kn.read(ks, spec))
    assert back == spec
    for n, grid in zip((2, 3, 4, 6, 8), sched.levels[1:]):
        assert len(grid) == n and grid[0] == 2.0 and grid[-1] == 20.0  # uniform 2-20 N covers the 5 N design force
        assert np.allclose(np.diff(np.log(grid)), np.log(10.0) / (n - 1), rtol=0, atol=1e-3)  # 4 significant digits
    moved = kn.apply(ks, spec, np.array([3.0, 4.0, 1.0, 1.0]))
    assert moved.delay_samples == 3 and moved.simulation.delay_samples == 0  # the true delay stays
    assert moved.schedule == sched.levels[4] and moved.schedule_on == "reference"
    assert moved.reference_filter == "plant_zero"
    off = kn.apply(ks, moved, np.array([0.0, 0.0, 1.0, 0.0]))  # the schedule back off: no schedule_on
    assert off.schedule == () and off.schedule_on == "estimate"
    six = ", ".join(f"{f:g}" for f in sched.levels[4])
    assert kn.labels(ks, np.array([3.0, 4.0, 1.0, 1.0])) == [
        ("delay_samples", "3"), ("schedule", f"[{six}] N"), ("schedule_on", "reference"), ("reference_filter", "plant_zero")]


def test_the_delay_poles_move_together_at_one_radius_in_the_z_plane():
    spec = load_spec(ROBUST).replace(delay_samples=2)
    ks, _ = kn.knobs(spec, ["delay_poles"])
    assert kn.read(ks, spec).tolist() == [0.0]  # the default: z = 0
    moved = kn.apply(ks, spec, np.array([0.5]))
    assert len(moved.delay_poles) == 2
    assert [abs(np.exp(p * spec.sample_time)) for p in moved.delay_poles] == pytest.approx([0.5, 0.5], rel=1e-12)
    assert kn.read(ks, moved) == pytest.approx([0.5], rel=1e-12)
    assert kn.apply(ks, moved, np.array([0.0])).delay_poles == ()


def test_a_population_offers_its_members_as_the_design_tissue(tmp_path):
    pop = tmp_path / "tissues.yaml"
    pop.write_text("- {model: hunt_crossley, K: 1500.0, lambda: 40000.0, beta: 1.2}\n"
                   "- {model: hunt_crossley, K: 2600.0, lambda: 42000.0, beta: 1.3}\n")
    spec = load_spec(ROBUST)
    m = spec.as_mapping()
    m["uncertainty"]["tissue"] = {"population": str(pop)}
    from hcsynth import spec_from_dict

    spec = spec_from_dict(m, str(tmp_path / "s.yaml"))
    ks, left = kn.knobs(spec, ["tissue"])
    assert not left and ks[0].levels == (None, 0, 1)
    assert kn.apply(ks, spec, np.array([0.0])) == spec
    second = kn.apply(ks, spec, np.array([2.0])).contact
    assert second.model == "hunt_crossley" and second.params["K"] == 2600.0 and second.params["beta"] == 1.3


def test_asking_only_for_knobs_the_spec_does_not_allow_is_refused_with_the_reason():
    m = load_spec(ROBUST).as_mapping()
    m["uncertainty"]["robot"]["delay_samples"] = 0
    from hcsynth import spec_from_dict

    spec = spec_from_dict(m, "no-delay.yaml")
    with pytest.raises(SpecError, match="--free.*no delay.*allowed: a knob the spec allows: poles"):
        kn.knobs(spec, ["delay", "delay_poles"])


def test_a_pole_on_the_plant_zero_stays_on_it_when_the_design_tissue_moves():
    """zwick-population.yaml's third pole sits on the median specimen's plant zero -K/eta (as
    identify places it); designed on another member, the pole moves to that member's zero."""
    from hcsynth.physics.laws import zero_pole

    spec = load_spec(EXAMPLES / "tuning" / "zwick-population.yaml")
    assert spec.poles[2].real == -round(spec.contact.params["K"] / spec.contact.params["eta"], 4)
    ks, _ = kn.knobs(spec, ["poles", "tissue"])
    assert ks[0].names[2] == "pole3.log_to_plant_zero"
    x = kn.read(ks, spec)
    assert x[2] == 0.0
    for member in range(len(spec.uncertainty.population)):
        x[3] = member + 1.0
        moved = kn.apply(ks, spec, x)
        c = spec.uncertainty.population[member]
        assert moved.contact == c
        assert moved.poles[2].real == zero_pole(c) == -round(c.params["K"] / c.params["eta"], 4)
        assert moved.poles[:2] == pytest.approx(spec.poles[:2], rel=1e-12)  # the others stay where they were
    x[2] = math.log(2.0)
    assert kn.apply(ks, spec, x).poles[2].real == pytest.approx(2.0 * zero_pole(c), rel=1e-12)
