"""Identification: contact laws fitted to relaxation tests (docs/method.md, "Identification").

:mod:`~hcsynth.identify.data` reads tests and finds contact and phases,
:mod:`~hcsynth.identify.fit` fits the laws, :mod:`~hcsynth.identify.stats` compares the
fits, :mod:`~hcsynth.identify.protocol` makes synthetic tests,
:mod:`~hcsynth.identify.report` prints and emits specs and
:mod:`~hcsynth.identify.population` turns many tests into a tissue population.
"""

from .data import Relaxation, csv_text, load_csv, relaxation
from .fit import PHASES, Fit, fit, fit_all, identify, models, reconstruct, simulate_lag, simulate_strain_lag
from .protocol import relaxation_protocol, synthetic_test
from .report import PAPER_R, measured_r, report, spec_for, text
from .stats import candidates, kruskal_wallis, lowest_error, selected

__all__ = ["PHASES", "Fit", "Relaxation", "candidates", "csv_text", "fit", "fit_all", "identify", "models",
           "kruskal_wallis", "load_csv", "lowest_error", "reconstruct", "relaxation", "relaxation_protocol", "report",
           "selected", "PAPER_R", "measured_r", "simulate_lag", "simulate_strain_lag", "spec_for", "synthetic_test", "text"]
