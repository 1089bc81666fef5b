"""The FMUs' start values of a run: a controller's gains from its scenario ``design`` table (the
paper's closed form, a design JSON, or a fresh synthesis), then the scenario's parameters, then the
caller's overrides; names, types and ranges checked (``fmus.catalogue``) before anything is loaded.

Gains that need no synthesis — the paper's K1, L and regulator (eq. 24) with the PAC feedforward of
eq. (13), which is arithmetic — are computed here without the design library: a plain run then
does not import python-control or scipy.signal (about 1.5 s of every process). Anything else goes
through ``design.pipeline.design_controller``.
"""

from __future__ import annotations

import json
from pathlib import Path

from .. import __version__
from ..errors import ArmcosimError
from ..fmus.catalogue import SLAVES, override_problems, parameter_problems
from ..runtime import paper
from ..runtime.design_file import fmu_parameters
from ..scenario import Scenario, split_ref

CLOSED_FORM_REGULATORS = ("paper", "none")
DEFAULTS = {"lqg": "paper", "feedforward": "pac", "regulator": "paper", "nf": 3, "gamma2": 1.2, "seed": 0}


def _choices(spec: dict) -> dict:
    """The design choices of a table, the defaults where it says nothing."""
    return {**DEFAULTS, **{k: spec[k] for k in DEFAULTS if k in spec}}


def _model(spec: dict) -> tuple[dict, dict]:
    """(plant, desired) of a design table, Table I and case 1 where it says nothing."""
    given = spec.get("plant", {})
    plant = {key: float(given.get(key, paper.TABLE_I[key])) for key in ("m", "b", "k")}
    if "desired" in spec:
        desired = {key: float(spec["desired"][key]) for key in ("md", "bd", "kd")}
    else:
        r = [float(x) for x in spec.get("ratios", paper.DESIRED_RATIOS)]
        desired = {"md": r[0] * plant["m"], "bd": r[1] * plant["b"], "kd": r[2] * plant["k"]}
    return plant, desired


def closed_form(spec: dict) -> dict | None:
    """The design dict of a table whose gains are the paper's plus eq. (13), or None if it needs
    the design library. Same numbers, same arithmetic as ``design_controller``; no analysis."""
    choice = _choices(spec)
    if choice["lqg"] != "paper" or choice["feedforward"] != "pac" or choice["regulator"] not in CLOSED_FORM_REGULATORS:
        return None
    plant, desired = _model(spec)
    if (plant["m"], plant["b"], plant["k"]) != (paper.M, paper.B, paper.K):
        raise ArmcosimError("--lqg paper holds only for Table I and eq. (23); use --lqg optimal")
    K2, K3 = paper.pac_feedforward(plant["m"], plant["b"], plant["k"], desired["md"], desired["bd"], desired["kd"],
                                   paper.K1)
    if choice["regulator"] == "paper":
        Af, Bf, Cf = [list(r) for r in paper.AF], [list(r) for r in paper.BF], [list(r) for r in paper.CF]
    else:  # no regulator: a first-order filter that nothing drives and nothing reads
        Af, Bf, Cf = [[-1.0]], [[0.0]], [[0.0]]
    return {
        "armcosim": __version__,
        "inputs": choice,
        "plant": plant,
        "desired": desired,
        "gains": {"K1": [list(paper.K1)], "L": [[x] for x in paper.L], "K2": [list(K2)], "K3": K3,
                  "Af": Af, "Bf": Bf, "Cf": Cf},
        "source": "closed form: the paper's K1, L and regulator (eq. 24), the PAC feedforward of eq. (13); "
                  "'armcosim design' gives the norms and the passivity test of these gains",
    }


def synthesised(spec: dict) -> dict:
    """The design dict of a table that needs the design library (imported only here)."""
    from ..design.model import DesiredAdmittance, Plant, Weights
    from ..design.pipeline import design_controller

    plant_d, desired_d = _model(spec)
    choice = _choices(spec)
    return design_controller(Plant(**plant_d), Weights(), DesiredAdmittance(**desired_d), lqg=choice["lqg"],
                             feedforward=choice["feedforward"], regulator=choice["regulator"], nf=int(choice["nf"]),
                             gamma2=float(choice["gamma2"]), seed=int(choice["seed"]))


def controller_design(entry, base_dir: Path) -> dict:
    """The design dict of one controller entry of a scenario."""
    spec = dict(entry.design or {})
    if "file" in spec:
        path = Path(spec["file"])
        path = path if path.is_absolute() else base_dir / path
        try:
            return json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise ArmcosimError(f"fmus.{entry.name}.design: cannot read design file {path}: {exc}") from None
    return closed_form(spec) or synthesised(spec)


def controller_parameters(entry, base_dir: Path) -> tuple[dict, dict]:
    """(FMU parameters, design dict) for one controller entry of a scenario."""
    design = controller_design(entry, base_dir)
    try:
        return fmu_parameters(design), design
    except (ValueError, TypeError, KeyError) as exc:
        raise ArmcosimError(f"fmus.{entry.name}.design: {exc}") from None


def start_values(scenario: Scenario, parameters: dict | None) -> tuple[dict, dict]:
    """FMU start values and the designs behind them (designs first, so a bad design fails before
    anything loads); every value's name, type and range checked (the rest is the FMU's refusal)."""
    problems = override_problems(scenario.fmus, parameters or {}, "override")
    if problems:
        raise ArmcosimError("; ".join(problems))
    overrides: dict[str, dict] = {}
    for key, value in (parameters or {}).items():
        fmu, var = split_ref(key)
        overrides.setdefault(fmu, {})[var] = value
    starts, designs = {}, {}
    for name, entry in scenario.fmus.items():
        params = dict(entry.parameters)
        if entry.model == "ArmController":
            gains, design = controller_parameters(entry, scenario.path.parent)
            params = {**gains, **params}
            designs[name] = design
        params.update(overrides.get(name, {}))
        starts[name] = params
    problems = [problem for name, entry in scenario.fmus.items() if entry.model in SLAVES  # not an FMU from elsewhere
                for problem in parameter_problems(entry.model, starts[name], f"fmus.{name}")]
    if problems:
        raise ArmcosimError(f"{scenario.path}: start values refused before the run: " + "; ".join(problems))
    return starts, designs
