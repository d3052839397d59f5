"""A toy distribution family added through docs/extending.md, "An uncertainty
distribution": one file. The symmetric triangular distribution from low to high (its mode
in the middle), drawn by its closed-form quantile."""

import numpy as np

from hcsynth.distributions import Family, register_distribution


def _problem(a, b, sign):
    if not a < b:
        return "high", f"a number > low ({a!r})"
    if (sign == "positive" and not a > 0) or (sign == "nonneg" and not a >= 0):
        return "low", "a number > 0" if sign == "positive" else "a number >= 0"
    return None


def _quantile(a, b, u):
    u = np.asarray(u, dtype=float)
    w = b - a
    return np.where(u < 0.5, a + w * np.sqrt(u / 2.0), b - w * np.sqrt((1.0 - u) / 2.0))


TRIANGULAR = register_distribution(Family(
    name="triangular", keys=("low", "high"),
    description="symmetric triangular from low to high (mode in the middle)",
    problem=_problem, support=lambda a, b: (a, b), quantile=_quantile, b_sign="item"))
