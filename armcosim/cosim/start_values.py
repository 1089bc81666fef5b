"""Gains for a controller FMU from a scenario's ``design`` table: the paper's, a design JSON, or a
fresh synthesis — turned into the FMU's parameter names."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..design.api import design_controller, gains_from_json
from ..design.model import DesiredAdmittance, Plant, Weights
from ..errors import ArmcosimError


def fmu_parameters(design: dict) -> dict:
    """FMU parameter names -> values for a design dict (``armcosim design`` JSON)."""
    g = gains_from_json(design)
    out = {"K3": g.K3, "nf": int(g.Af.shape[0])}
    for name, vec in (("K1", g.K1), ("L", g.L), ("K2", g.K2)):
        for i, v in enumerate(np.ravel(vec)):
            out[f"{name}[{i + 1}]"] = float(v)
    for i in range(g.Af.shape[0]):
        out[f"Bf[{i + 1}]"] = float(g.Bf[i, 0])
        out[f"Cf[{i + 1}]"] = float(g.Cf[0, i])
        for j in range(g.Af.shape[0]):
            out[f"Af[{i + 1},{j + 1}]"] = float(g.Af[i, j])
    for key, value in {**design.get("plant", {}), **design.get("desired", {})}.items():
        out[key] = float(value)
    return out


def controller_parameters(entry, base_dir: Path) -> tuple[dict, dict]:
    """(FMU parameters, design dict) for one controller entry of a scenario."""
    spec = dict(entry.design or {})
    where = f"fmus.{entry.name}.design"
    if "file" in spec:
        path = Path(spec["file"])
        path = path if path.is_absolute() else base_dir / path
        try:
            design = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise ArmcosimError(f"{where}: cannot read design file {path}: {exc}") from None
        return fmu_parameters(design), design
    plant_d = spec.get("plant", {})
    plant = Plant(**{k: float(plant_d[k]) for k in ("m", "b", "k") if k in plant_d})
    if "ratios" in spec:
        r = spec["ratios"]
        if not (isinstance(r, list) and len(r) == 3):
            raise ArmcosimError(f"{where}: 'ratios' must be [md/m, bd/b, kd/k]")
        desired = DesiredAdmittance.from_ratios(plant, *[float(x) for x in r])
    elif "desired" in spec:
        d = spec["desired"]
        desired = DesiredAdmittance(float(d["md"]), float(d["bd"]), float(d["kd"]))
    else:
        desired = DesiredAdmittance.from_ratios(plant, 0.2, 0.2, 0.2)
    known = {"plant", "ratios", "desired", "lqg", "feedforward", "regulator", "nf", "gamma2", "seed"}
    unknown = sorted(set(spec) - known)
    if unknown:
        allowed = ", ".join(sorted(known | {"file"}))
        raise ArmcosimError(f"{where}: unknown key(s) {', '.join(unknown)}; allowed: {allowed}")
    design = design_controller(plant, Weights(), desired, lqg=spec.get("lqg", "paper"),
                               feedforward=spec.get("feedforward", "pac"), regulator=spec.get("regulator", "paper"),
                               nf=int(spec.get("nf", 3)), gamma2=float(spec.get("gamma2", 1.2)),
                               seed=int(spec.get("seed", 0)))
    return fmu_parameters(design), design
