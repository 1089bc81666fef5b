"""Each model's ``[ranges]`` table (model.toml) against both kinds' own refusals, bound by bound.

The loader checks start values against the table alone (no model runs); the FMUs refuse them at
initialisation: the C kind by checks generated from the same table, the Python kind by its own
code. These tests keep all three in step: every value just outside a bound is refused by both
kinds in the loader's words; the values on or just inside every bound are accepted together; and
the modelDescription carries the table's closed ends as min / max."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from fmpy import read_model_description

from armcosim.cosim.fmu_open import open_instance
from armcosim.cosim.instance import FmuCallError
from armcosim.fmus.catalogue import catalogue, parameter_problems
from armcosim.fmus.registry import models

SCENARIOS = Path(__file__).resolve().parent.parent / "armcosim" / "scenarios"
RANGED = [m.name for m in models() if m.ranges]


def _integer(model: str, name: str) -> bool:
    return catalogue(model)[name][0] == "Integer"


def outside(model: str, name: str) -> list:
    """The values just beyond each end of the range (the open end itself)."""
    r, integer = models_by_name()[model].ranges[name], _integer(model, name)
    if r.choices:
        return ["no such " + name]
    out = []
    if r.low is not None:
        out.append(int(r.low) - 1 if integer else (r.low if r.low_open else math.nextafter(r.low, -math.inf)))
    if r.high is not None:
        out.append(int(r.high) + 1 if integer else (r.high if r.high_open else math.nextafter(r.high, math.inf)))
    return out


def inside(model: str, name: str) -> list:
    """The values on each closed end, or just inside an open one."""
    r, integer = models_by_name()[model].ranges[name], _integer(model, name)
    if r.choices:
        return [r.choices[0], r.choices[-1]]
    out = []
    if r.low is not None:
        out.append(int(r.low) if integer else (math.nextafter(r.low, math.inf) if r.low_open else r.low))
    if r.high is not None:
        out.append(int(r.high) if integer else (math.nextafter(r.high, -math.inf) if r.high_open else r.high))
    return out


def models_by_name() -> dict:
    return {m.name: m for m in models()}


def refusal(path, start: dict) -> str | None:
    """The FMU's refusal of ``start`` (at the set call or at initialisation), or None."""
    inst = open_instance(path, "check")
    try:
        inst.set_start(start)
        inst.initialise(0.0, 1.0)
        return None
    except FmuCallError as exc:
        return str(exc)
    finally:
        inst.close()


def test_every_ranged_name_is_a_parameter_of_its_model():
    """A range names a parameter the model has (a typo would check nothing)."""
    for name in RANGED:
        cat = catalogue(name)
        for param in models_by_name()[name].ranges:
            assert param in cat and cat[param][1] == "parameter", (name, param)
            assert cat[param][0] in ("Real", "Integer", "String"), (name, param)


@pytest.mark.parametrize("model", RANGED)
def test_both_kinds_refuse_every_value_just_outside_a_bound(kind_fmus, model):
    for name in models_by_name()[model].ranges:
        for value in outside(model, name):
            said = refusal(kind_fmus[model], {name: value})
            loader = parameter_problems(model, {name: value}, "p")
            assert len(loader) == 1, (model, name, value, loader)
            # the FMU words it as the loader does (at the set call, the FMU may say it its own way)
            assert said is not None and (loader[0].removeprefix("p: ") in said or
                                         (name in said and "initialisation" not in said)), (model, said, loader)


# a controller's plant and desired model just above 0 is a degenerate design the FMU refuses by its
# own rules (Af not Hurwitz, a discretisation that overflows): their open ends are checked by the
# refusal test alone
DEGENERATE_AT_AN_OPEN_END = {"ArmController": {"m", "b", "k", "md", "bd", "kd"}}
# and nf = 12 needs a 12 x 12 Af that is Hurwitz (a rule of two parameters): the paper's 3 x 3 and -1 below
TOGETHER = {"ArmController": {f"Af[{i},{i}]": -1.0 for i in range(4, 13)}}


@pytest.mark.parametrize("model", RANGED)
def test_both_kinds_accept_every_bound_and_the_loader_too(kind_fmus, model):
    table = models_by_name()[model].ranges
    skip = DEGENERATE_AT_AN_OPEN_END.get(model, set())
    for which in (0, -1):  # every parameter at its low ends, then every one at its high ends
        start = {name: inside(model, name)[which] for name in table if name not in skip}
        assert refusal(kind_fmus[model], {**TOGETHER.get(model, {}), **start}) is None, (model, start)
        assert parameter_problems(model, start, "p") == [], (model, start)


@pytest.mark.parametrize("model", RANGED)
def test_the_description_carries_the_closed_ends(kind_fmus, model):
    md = read_model_description(str(kind_fmus[model]))
    declared = {v.name: v for v in md.modelVariables}
    for name, r in models_by_name()[model].ranges.items():
        if r.choices:
            continue  # a String has no bounds in a modelDescription
        v = declared[name]
        low = None if r.low is None or r.low_open else r.low
        high = None if r.high is None or r.high_open else r.high
        assert (None if v.min is None else float(v.min)) == low, (model, name, v.min)
        assert (None if v.max is None else float(v.max)) == high, (model, name, v.max)


def test_the_loader_reports_every_range_problem_of_a_file_in_one_pass(tmp_path):
    """Three bad values of two FMUs, a type error among them: every one in the same error."""
    from armcosim.errors import ArmcosimError
    from armcosim.scenario import load

    scenario = tmp_path / "bad.toml"
    scenario.write_text(f'base = "{SCENARIOS / "fig10.toml"}"\nname = "bad"\n'
                        '[fmus.plant.parameters]\nm = -1.0\nsubsteps = 0\n'
                        '[fmus.controller.parameters]\nmd = 0.0\nkd = "x"\nlaw = "nacc"\n')
    with pytest.raises(ArmcosimError) as err:
        load(str(scenario))
    text = str(err.value)
    for part in ("m = -1.0: must be finite and > 0", "substeps = 0: must be an integer 1..10000",
                 "md = 0.0: must be finite and > 0", "kd: = 'x' must be a number",
                 "law = 'nacc': allowed values are complementary, pd, nac, tda, eso"):
        assert part in text, text


def test_the_c_kind_writes_a_number_as_python_repr_does(tmp_path):
    """The C messages name a value as the Python kind and the loader do (problems.h's repr_real):
    2 000 random doubles over 600 decades, and the edges, each equal to ``repr``."""
    import random
    import subprocess

    from armcosim.builder.native import COMMON, compiler

    rng = random.Random(7)
    xs = [rng.uniform(-1, 1) * 10 ** rng.randint(-300, 300) for _ in range(2000)]
    xs += [5.0, -1.0, 0.1, 1e-4, 1e-5, 1e15, 1e16, 1e6, -5e-324, 0.0, -0.0, 2 / 3, 0.1 + 0.2, 1.7976931348623157e308]
    source = tmp_path / "repr.c"
    source.write_text('#include "problems.h"\nint main(void) {\n    static const double xs[] = {'
                      + ", ".join(x.hex() for x in xs) + '};\n    char buf[32];\n'
                      '    for (unsigned i = 0; i < sizeof xs / sizeof xs[0]; i++)\n'
                      '        printf("%s\\n", repr_real(xs[i], buf));\n'
                      '    return 0;\n}\n')
    subprocess.run([compiler(), "-std=c99", "-I", str(COMMON), str(source), "-o", str(tmp_path / "repr"), "-lm"],
                   check=True)
    out = subprocess.run([str(tmp_path / "repr")], capture_output=True, text=True, check=True).stdout.split()
    assert out == [repr(x) for x in xs]
