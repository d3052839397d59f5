"""hcsynth/robust/sampling.py: draws that depend on (seed, index) alone, with their laws' moments."""

import numpy as np
import yaml

import hcsynth
from hcsynth.rng import uniforms
from hcsynth.robust.run import robustness
from hcsynth.robust.sampling import draw_samples

from conftest import EXAMPLES
from helpers import robust_spec


ROBUST = EXAMPLES / "robust-hc-p5.yaml"


def test_draws_depend_on_seed_and_index_alone():
    unc = hcsynth.load_spec(ROBUST).uncertainty
    whole = draw_samples(unc, np.arange(0, 40))
    part = draw_samples(unc, np.arange(25, 31))
    for k in whole.tissue:
        assert np.array_equal(whole.tissue[k][25:31], part.tissue[k])
    assert np.array_equal(whole.gain[25:31], part.gain) and np.array_equal(whole.final[25:31], part.final)
    assert not np.array_equal(draw_samples(unc.__class__(**{**unc.__dict__, "seed": 1}), np.arange(40)).gain,
                              whole.gain)


def test_distributions_have_their_moments():
    from hcsynth.robust.sampling import draw
    from hcsynth.spec import Dist

    u = uniforms(3, 40, np.arange(200000))
    assert 0 < u.min() and u.max() < 1 and abs(u.mean() - 0.5) < 0.005
    n = draw(Dist("normal", 2.0, 0.5), u)
    assert abs(n.mean() - 2.0) < 0.01 and abs(n.std() - 0.5) < 0.01
    ln = draw(Dist("lognormal", 3.0, 1.2), u)
    assert ln.min() > 0 and abs(ln.mean() - 3.0) < 0.03 and abs(ln.std() - 1.2) < 0.05
    c = draw(Dist("choice", values=(0.0, 1.0, 5.0)), u)
    assert set(np.unique(c)) == {0.0, 1.0, 5.0} and all(abs(np.mean(c == v) - 1 / 3) < 0.01 for v in (0, 1, 5))
    un = draw(Dist("uniform", 2.0, 20.0), u)
    assert 2.0 < un.min() and un.max() < 20.0


def test_a_population_file_is_sampled(tmp_path):
    pop = [{"model": "hunt_crossley", "K": 1500.0, "lambda": 40000.0, "beta": 1.2},
           {"contact": {"model": "kelvin_boltzmann", "K": 636.05, "eta": 156.92, "gamma": 0.052}, "source": "x.csv"}]
    (tmp_path / "pop.yaml").write_text(yaml.safe_dump(pop))
    p = robust_spec(tmp_path, tissue={"population": "pop.yaml"}, robot={"delay_samples": 0, "gain": 1.0},
                    reference={"final": 5.0})
    spec = hcsynth.load_spec(p)
    res = robustness(spec, samples=20, engine="c")
    per = res.per_sample
    assert set(per["tissue_model"]) == {"hunt_crossley", "kelvin_boltzmann"}
    d = hcsynth.design(spec)
    for c in spec.uncertainty.population:  # each sample is the closed loop on its drawn tissue
        m = hcsynth.metrics(hcsynth.simulate(d, tissue=c), spec.simulation.reference)
        sel = per["tissue_model"] == c.model
        assert np.allclose(per["mfe_n"][sel], m["mfe_n"], rtol=1e-9)
        assert np.allclose(per["tissue.K"][sel], c.params["K"])
