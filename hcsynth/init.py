"""``hcsynth init``: a commented starting spec for any law that can be designed on."""

from __future__ import annotations

from .errors import SpecError
from .spec import check_name
from .physics.laws import LAWS, MAXWELL_REASON, Contact, zero_pole

#: starting parameters: the paper's tissue (eq. 39) and its Table 2 identifications
STARTS = {
    "hunt_crossley": {"K": 2000.0, "lambda": 40000.0, "beta": 1.23},
    "kelvin_boltzmann": {"K": 636.05, "eta": 156.92, "gamma": 0.052},
    "kelvin_voigt": {"K": 629.11, "b": 112.72},
    "elastic": {"K": 628.92},
    # the paper's tissue stiffness, relaxing to a third of its instantaneous response in 0.5 s (illustrative)
    "qlv": {"K": 2000.0, "eta": 3000.0, "gamma": 0.5, "beta": 1.23},
}
UNITS = {("hunt_crossley", "K"): "N/m^beta", ("hunt_crossley", "lambda"): "N s/m^(beta+1)",
         ("hunt_crossley", "beta"): "-", ("kelvin_boltzmann", "K"): "N/m", ("kelvin_boltzmann", "eta"): "N s/m",
         ("kelvin_boltzmann", "gamma"): "s", ("kelvin_voigt", "K"): "N/m", ("kelvin_voigt", "b"): "N s/m",
         ("elastic", "K"): "N/m", ("qlv", "K"): "N/m^beta", ("qlv", "eta"): "N s/m^beta", ("qlv", "gamma"): "s",
         ("qlv", "beta"): "-"}


def starting_spec(model: str, name: str | None = None) -> str:
    """The YAML text of a spec designing on ``model`` (``hcsynth design`` accepts it as it is)."""
    if model not in STARTS:
        raise SpecError("<arguments>", "--model", repr(model),
                        MAXWELL_REASON if model in LAWS and not LAWS[model].designable else "one of " + ", ".join(STARTS))
    name = check_name(name) if name is not None else f"my_{model}"
    params = "\n".join(f"  {k}: {v!r}{' ' * max(1, 12 - len(repr(v)) - len(k))}# [{UNITS[(model, k)]}]"
                       for k, v in STARTS[model].items())
    poles = "[-5.0, -5.0]"
    third = ""
    if model == "kelvin_boltzmann":  # the paper's convention
        poles, third = "[-5.0, -5.0, -25.0]", "  # the third (lag) pole: the examples use -5p"
    elif LAWS[model].lag:
        poles = f"[-5.0, -5.0, {zero_pole(Contact(model, STARTS[model]))!r}]"
        third = "  # the third on the plant's zero -K/eta (examples/qlv-p5.yaml)"
    ref = ("" if model == "elastic" else
           "\n  # reference_filter: none  # the third pole already cancels the plant's zero (plant_zero is refused)"
           if LAWS[model].lag and model != "kelvin_boltzmann" else
           "\n  # reference_filter: plant_zero  # r through a filter on the plant's zero: no overshoot from it")
    return f"""# A starting spec written by hcsynth init (every key: docs/spec.md). Edit, then:
#     hcsynth design {name}.yaml && hcsynth simulate {name}.yaml --plot step.png
name: {name}                 # the C prefix of every generated symbol
sample_time: 0.001          # Ts [s]
robot:
  velocity_damping: 0.05    # Kv [1/s] of the inverse-dynamics axis (U = xdd + Kv xd)
  delay_samples: 0          # the known loop delay [samples] to design for
contact:                    # the law the controller is designed on
  model: {model}
{params}
operating_point:
  force: 5.0                # F_d [N], the linearization point
design:
  poles: {poles}          # continuous closed-loop poles [rad/s]{third}{ref}
observer:
  Qx: 1.0e-6                # process covariance of the plant states
  Qp: 1.0e-2                # of the active state (the model error)
  R: 0.005                  # measurement covariance [N^2]
limits:
  u_max: 50.0               # |U| bound [m/s^2]
  force_max: 15.0           # a measured force above this sets FORCE_LIMIT [N]
  # force_valid_max: 100.0  # sensor plausibility: |y| above this is a glitch, ignored [N]
simulation:
  duration: 6.0             # [s]
  reference: {{initial: 0.5, final: 5.0, step_time: 0.5}}  # [N, N, s]
codegen:
  precision: double         # float for a Cortex-M4F
"""
