"""hcsynth/identify/protocol.py: the relaxation test's phases."""

import numpy as np
import pytest

from hcsynth import identify as idf
from hcsynth.identify.data import relaxation
from hcsynth.physics.laws import Contact

from conftest import TRUTH
from helpers import law_force, zwick, zwick_like


HC = {"K": 3e4, "lambda": 2e5, "beta": 2.1}


def test_the_ramp_is_the_papers_protocol():
    t, x = idf.relaxation_protocol(Contact("hunt_crossley", TRUTH["hunt_crossley"]))
    x0 = (0.5 / 2000.0) ** (1 / 1.23)
    assert x[0] == pytest.approx(x0) and np.max(x) == pytest.approx(x0 + 0.015)
    assert np.sum(x >= x0 + 0.015 - 1e-12) * 1e-3 == pytest.approx(20.0, abs=0.002)
    assert t[1] - t[0] == pytest.approx(1e-3)


def test_phases_come_from_the_protocol_in_the_data():
    t, x = zwick_like()
    data = relaxation(t, x, law_force("hunt_crossley", HC, t, x) + 0.015)
    ramp, hold, unload = (data.phases[k] for k in ("ramp", "hold", "unload"))
    assert t[hold[0]] == pytest.approx(6.4, abs=0.05)  # the indenter stops at 0.4 + 6 s
    assert hold[1] == len(t) and unload[0] == unload[1]  # the test ends in the hold
    d = relaxation(*idf.relaxation_protocol(Contact("hunt_crossley", {"K": 2000.0, "lambda": 4e4, "beta": 1.23})),
                   np.ones(21601))
    assert d.t[d.phases["hold"][0]] == pytest.approx(0.6, abs=0.01)  # the paper's: 0.1 s rest, 0.5 s ramp
    assert d.t[d.phases["unload"][0]] == pytest.approx(20.6, abs=0.01)  # within 0.5 % of the depth
    # measured: the hold begins where the machine stops moving
    m = idf.load_csv(zwick("RDG2_1A.csv"))
    still = np.nonzero(np.abs(np.diff(m.x)) < 1e-6)[0]
    first_still = still[still > m.start][0]
    assert abs(m.phases["hold"][0] - first_still) <= 2
