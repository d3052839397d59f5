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
    assert [k.name for k in ks] == ["poles", "Qx", "Qp", "R"] and "hunt_crossley" in left[0]
    with pytest.raises(SpecError, match="--free"):
        kn.knobs(spec, ["gains"])
