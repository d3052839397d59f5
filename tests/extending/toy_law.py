"""A toy contact law added through docs/extending.md, "A contact law": one file.

A stiffening Kelvin-Voigt tissue, F = K x + k3 x^3 + b dx/dt: a spring that hardens with
depth (the cubic term) in parallel with a damper. Every stage derives its handling from
the Law's facts: the spec parser, the design's linearization (CasADi), the simulation and
the robustness batch (numpy), the C robustness engine (CasADi prints the law), the schema
and ``hcsynth init``.
"""

from hcsynth.physics.laws import Law, register_law

STIFFENING = register_law(Law(
    name="stiffening_kelvin_voigt",
    parameters=("K", "k3", "b"),
    rhs=lambda p, x, xd, de="beta": p["K"] * x + p["k3"] * x * x * x + p["b"] * xd,
    units={"K": "N/m", "k3": "N/m^3", "b": "N s/m"},
    kinds={"K": "linear", "k3": "linear", "b": "linear"},
    description="a hardening spring and a damper in parallel: F = K x + k3 x^3 + b dx/dt",
    start={"K": 600.0, "k3": 2.0e6, "b": 100.0},
))
