"""hcsynth/identify/data.py: reading a relaxation test: contact, offset, units, bad data."""

import json
import numpy as np
import pytest

from hcsynth import identify as idf
from hcsynth.identify.data import relaxation
from hcsynth.physics.laws import Contact

from conftest import run_cli, TRUTH
from helpers import law_force, one_line_exit_2, zwick, zwick_like


BAD = {
    "missing-column.csv": ("t,x\n" + "".join(f"{i},0.1\n" for i in range(60)), "header"),
    "non-numeric.csv": ("t,x,F\n" + "".join(f"{i},0.1,1\n" for i in range(30)) + "30,abc,1\n", "line 32"),
    "nan.csv": ("t,x,F\n" + "".join(f"{i},0.1,1\n" for i in range(30)) + "30,0.1,nan\n", "line 32"),
    "time-backwards.csv": ("t,x,F\n" + "".join(f"{i},0.1,1\n" for i in range(50)) + "3,0.1,1\n", "line 52"),
    "too-short.csv": ("t,x,F\n" + "".join(f"{i},0.1,1\n" for i in range(10)), "<samples>"),
    "no-contact.csv": ("t,x,F\n" + "".join(f"{i},0,0.01\n" for i in range(60)), "x"),
    "empty.csv": ("", "<file>"),
    "ragged.csv": ("t,x,F\n" + "".join(f"{i},0.1,1\n" for i in range(50)) + "50,0.1\n", "line 52"),
}


HC = {"K": 3e4, "lambda": 2e5, "beta": 2.1}


def test_offset_before_contact_is_estimated_and_removed(tmp_path):
    t, x, F = idf.synthetic_test(Contact("kelvin_voigt", TRUTH["kelvin_voigt"]), noise_std=0.005, seed=1)
    pre = 200
    t2 = np.concatenate([np.arange(pre) * 1e-3, t + pre * 1e-3])
    x2 = np.concatenate([np.zeros(pre), x])
    F2 = np.concatenate([0.02 + 0.005 * np.random.default_rng(0).standard_normal(pre), F + 0.02])
    path = tmp_path / "offset.csv"
    path.write_text(idf.csv_text(t2, x2, F2))
    data, fits = idf.identify(path, "kelvin_voigt")
    assert fits[0].offset_n == pytest.approx(0.02, abs=0.002)
    assert fits[0].parameters["K"] == pytest.approx(629.11, rel=0.01)


def test_uneven_sampling_is_allowed(tmp_path):
    t, x, F = idf.synthetic_test(Contact("hunt_crossley", TRUTH["hunt_crossley"]), noise_std=0.01, seed=2)
    keep = np.sort(np.random.default_rng(1).choice(len(t), len(t) // 2, replace=False))
    path = tmp_path / "uneven.csv"
    path.write_text(idf.csv_text(t[keep], x[keep], F[keep]))
    _, fits = idf.identify(path, "hunt_crossley")
    assert fits[0].parameters["beta"] == pytest.approx(1.23, rel=0.02)


@pytest.mark.parametrize("name", list(BAD))
def test_bad_data_exits_2_with_what_and_where(name, tmp_path):
    text, where = BAD[name]
    path = tmp_path / name
    path.write_text(text)
    code, out, err = run_cli("identify", path, "--model", "all")
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and name in err and where in err and "Traceback" not in err


def test_contact_is_found_from_the_force_and_an_approach_in_air_does_not_bias_beta(tmp_path):
    t, x = zwick_like(approach=0.001)
    F = law_force("hunt_crossley", HC, t, x, surface=0.001) + 0.015
    F = F + 0.002 * np.random.default_rng(4).standard_normal(len(t))
    data = relaxation(t, x, F)
    true_contact = 0.4 + 1.0  # 1 mm of air at 1 mm/s
    assert data.contact_time_s >= true_contact - 0.05  # never in the air
    f = idf.fit(data, "hunt_crossley")
    assert f.surface_m == pytest.approx(0.001, abs=3e-4)
    assert f.parameters["beta"] == pytest.approx(HC["beta"], rel=0.03)
    # the same tissue without the approach gives the same law
    t2, x2 = zwick_like()
    F2 = law_force("hunt_crossley", HC, t2, x2) + 0.015 + 0.002 * np.random.default_rng(4).standard_normal(len(t2))
    g = idf.fit(relaxation(t2, x2, F2), "hunt_crossley")
    assert f.parameters["beta"] == pytest.approx(g.parameters["beta"], rel=0.03)
    path = tmp_path / "approach.csv"
    path.write_text(idf.csv_text(t, x, F))
    code, out, err = run_cli("identify", path, "--model", "hunt_crossley", "--json")
    rep = json.loads(out)
    assert rep["data"]["contact_time_s"] >= true_contact - 0.05 and "surface_m" in rep["fits"][0]


def test_data_in_millimetres_or_millinewtons_is_warned(tmp_path):
    m = np.loadtxt(zwick("RDG15A.csv"), delimiter=",", skiprows=1)
    mm = tmp_path / "mm.csv"
    mm.write_text(idf.csv_text(m[:, 0], m[:, 1] * 1e3, m[:, 2]))
    code, _, err = run_cli("identify", mm, "--model", "elastic")
    assert code == 0 and "warning" in err and "mm" in err
    mn = tmp_path / "mn.csv"
    mn.write_text(idf.csv_text(m[:, 0], m[:, 1], m[:, 2] * 1e4))
    code, _, err = run_cli("identify", mn, "--model", "elastic")
    assert code == 0 and "warning" in err and "newtons" in err
    code, _, err = run_cli("identify", zwick("RDG15A.csv"), "--model", "elastic")
    assert code == 0 and "warning" not in err


def test_a_csv_cell_with_an_underscore_is_not_a_number(tmp_path):
    p = tmp_path / "u.csv"
    p.write_text("t,x,F\n" + "".join(f"{0.01 * k:.2f},0.001,1_0\n" for k in range(60)))
    err = one_line_exit_2(["identify", p, "--model", "elastic"], "line 2")
    assert "'1_0'" in err
