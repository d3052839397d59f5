"""hcsynth/robust/report.py: requirements, their confidence intervals, the reports."""

import pytest

from conftest import EXAMPLES


def test_a_requirement_resting_on_too_few_samples_says_so_and_intervals_are_exact():
    import scipy.stats

    from hcsynth import load_spec, robustness
    from hcsynth.robust import report as rep
    from hcsynth.robust.summary import clopper_pearson

    s = robustness(load_spec(EXAMPLES / "robust-hc-p5.yaml"), samples=1, engine="numpy").summary
    req = rep.Requirement("p_unstable<=0")
    assert req.holds(s) and "rests on 1 samples" in req.caveat(s)
    assert "caution:" in rep.text(s, [req])
    lo, hi = clopper_pearson(3, 40)  # against scipy's own exact binomial interval
    ci = scipy.stats.binomtest(3, 40).proportion_ci(0.95, method="exact")
    assert (lo, hi) == pytest.approx((ci.low, ci.high), rel=1e-9)
    assert clopper_pearson(0, 1)[1] == pytest.approx(0.975)
