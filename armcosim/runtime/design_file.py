"""The design JSON written by ``armcosim design`` (or by a run that synthesised its gains), read the
one way everything reads it: the controller FMU's ``design_file``, the master's start values and
the discretisation of the design library.

The gains live once, in the ``gains`` table: K1 (1×2), L (2×1), K2 (1×2), K3, Af (nf×nf),
Bf (nf×1), Cf (1×nf), as nested lists; ``plant`` and ``desired`` hold m, b, k and md, bd, kd.
"""

from __future__ import annotations

GAIN_NAMES = ("K1", "L", "K2", "K3", "Af", "Bf", "Cf")
MODEL_NAMES = ("m", "b", "k", "md", "bd", "kd")


def _flat(value) -> list[float]:
    """A number or a nested list of numbers, flattened row by row."""
    if isinstance(value, (list, tuple)):
        return [x for item in value for x in _flat(item)]
    return [float(value)]


def gains(design: dict) -> dict:
    """The ``gains`` table, checked for its keys (a missing one is named, never guessed)."""
    table = design.get("gains") if isinstance(design, dict) else None
    if not isinstance(table, dict):
        raise ValueError("design file: no 'gains' table (write it with 'armcosim design')")
    missing = [name for name in GAIN_NAMES if name not in table]
    if missing:
        raise ValueError(f"design file: gains {', '.join(missing)} missing")
    return table


def law_parameters(design: dict) -> dict:
    """The control laws' parameters (lists, as ``make_law`` takes them) from a design."""
    g = gains(design)
    af = [[float(x) for x in row] for row in g["Af"]]
    nf = len(af)
    bf, cf = _flat(g["Bf"]), _flat(g["Cf"])
    if any(len(row) != nf for row in af) or len(bf) != nf or len(cf) != nf:
        raise ValueError(f"design file: Af must be nf x nf, Bf nf x 1, Cf 1 x nf (nf = {nf})")
    model = {**design.get("plant", {}), **design.get("desired", {})}
    return {**{key: float(model[key]) for key in MODEL_NAMES if key in model},
            "K1": _flat(g["K1"]), "L": _flat(g["L"]), "K2": _flat(g["K2"]), "K3": float(g["K3"]),
            "Af": af, "Bf": [[x] for x in bf], "Cf": [cf]}


def fmu_parameters(design: dict) -> dict:
    """The controller FMU's scalar parameters (``K1[1]``, ``Af[2,3]``, ``nf``, ...) from a design."""
    law = law_parameters(design)
    nf = len(law["Af"])
    out = {"K3": law["K3"], "nf": nf}
    for name in ("K1", "L", "K2"):
        out.update({f"{name}[{i + 1}]": v for i, v in enumerate(law[name])})
    for i in range(nf):
        out[f"Bf[{i + 1}]"] = law["Bf"][i][0]
        out[f"Cf[{i + 1}]"] = law["Cf"][0][i]
        out.update({f"Af[{i + 1},{j + 1}]": law["Af"][i][j] for j in range(nf)})
    out.update({key: law[key] for key in MODEL_NAMES if key in law})
    return out
