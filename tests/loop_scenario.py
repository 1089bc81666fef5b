"""The scenario most tests run: one joint of model (4) in closed loop with the controller (plant
outputs → controller → plant) and a human torque; each test changes only what it is about."""

from __future__ import annotations

from pathlib import Path

TEMPLATE = """
name = "{name}"
duration = {duration}
step = {step}
seed = {seed}
algorithm = "{algorithm}"
{top}
[fmus.plant]
model = "ArmPlant"
parameters = {{ linear = true }}
[fmus.controller]
model = "ArmController"
parameters = {{ {controller} }}
{design}
[[connections]]
from = "plant.theta_meas"
to = "controller.theta_meas"
noise_psd = {noise}
[[connections]]
from = "plant.tau_meas"
to = "controller.tau_meas"
[[connections]]
from = "controller.u"
to = "plant.u"
[[inputs]]
name = "human"
to = "plant.tau"
{rate}
signal = {human}
{extra}
"""

DEFAULTS = dict(name="t", duration=4.0, step=1e-3, seed=1, algorithm="gauss-seidel", noise=0.0,
                controller='law = "complementary"', design="design = { ratios = [0.2, 0.2, 0.2] }",
                human='{ kind = "sine", amplitude = 10.0, frequency = 0.5 }', rate='rate_to = "plant.tau_rate"',
                top="", extra="[checks]\nmax_error = 0.5")


def write_loop(directory: Path, **changes) -> Path:
    """``directory/<name>.toml`` with the defaults above, ``changes`` replacing any of them."""
    unknown = set(changes) - set(DEFAULTS)
    if unknown:
        raise TypeError(f"no such scenario setting: {sorted(unknown)}")
    values = {**DEFAULTS, **changes}
    path = Path(directory) / f"{values['name']}.toml"
    path.write_text(TEMPLATE.format(**values))
    return path
