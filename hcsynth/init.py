"""``hcsynth init``: a commented starting spec for any law that can be designed on."""

from __future__ import annotations

from .errors import SpecError
from .spec import check_name
from .physics.laws import LAWS, Contact, zero_pole



def offered() -> tuple[str, ...]:
    """The laws ``init`` writes a spec for: every designable law with starting parameters."""
    return tuple(k for k, law in LAWS.items() if law.designable and law.start is not None)


def starting_spec(model: str, name: str | None = None) -> str:
    """The YAML text of a spec designing on ``model`` (``hcsynth design`` accepts it as it is)."""
    if model not in offered():
        raise SpecError("<arguments>", "--model", repr(model),
                        LAWS[model].refusal if model in LAWS and LAWS[model].refusal else "one of " + ", ".join(offered()))
    law = LAWS[model]
    name = check_name(name) if name is not None else f"my_{model}"
    params = "\n".join(f"  {k}: {v!r}{' ' * max(1, 12 - len(repr(v)) - len(k))}# [{law.units[k]}]"
                       for k, v in law.start.items())
    poles = "[-5.0, -5.0]"
    third = ""
    if law.lag and law.third_pole is not None:  # Kelvin-Boltzmann: the paper's convention
        poles, third = f"[-5.0, -5.0, {law.third_pole!r}]", "  # the third (lag) pole: the examples use -5p"
    elif law.lag:
        poles = f"[-5.0, -5.0, {zero_pole(Contact(model, law.start))!r}]"
        third = "  # the third on the plant's zero -K/eta (examples/qlv-p5.yaml)"
    damped = law.rhs(law.start, 1.0, 1.0) != law.rhs(law.start, 1.0, 0.0)  # a plant zero to filter
    ref = ("" if not damped else
           "\n  # reference_filter: none  # the third pole already cancels the plant's zero (plant_zero is refused)"
           if law.lag and law.third_pole is None else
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
# lifecycle:                # approach, contact and loss in the controller itself (docs/method.md)
#   approach_velocity: 0.01 # [m/s] toward the tissue while out of contact
#   contact_force: 0.2      # [N] engage the force loop once y >= it for contact_samples (3)
#   loss_force: 0.05        # [N] contact lost once y < it for loss_samples (5)
# requirements:             # each traced to its evidence by hcsynth report (docs/method.md)
#   - {{id: R-1, text: "nominal phase margin at least 30 deg", require: "phase_margin_deg.design>=30"}}
#   - {{id: R-2, text: "every compiled target equals the reference", require: verified}}
"""
