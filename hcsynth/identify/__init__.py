"""Identification: contact laws fitted to relaxation tests (docs/method.md, "Identification").

:mod:`~hcsynth.identify.data` reads tests, :mod:`~hcsynth.identify.fit` fits the laws,
:mod:`~hcsynth.identify.stats` compares the fits, :mod:`~hcsynth.identify.protocol`
makes synthetic tests and :mod:`~hcsynth.identify.report` prints and emits specs.
"""

from .data import Relaxation, csv_text, load_csv
from .fit import MODELS, TRANSIENT_S, Fit, fit, identify, reconstruct, simulate_lag
from .protocol import relaxation_protocol, synthetic_test
from .report import report, spec_for, text
from .stats import kruskal_wallis, lowest_error, selected

__all__ = ["MODELS", "TRANSIENT_S", "Fit", "Relaxation", "csv_text", "fit", "identify", "kruskal_wallis",
           "load_csv", "lowest_error", "reconstruct", "relaxation_protocol", "report", "selected", "spec_for",
           "simulate_lag", "synthetic_test", "text"]
