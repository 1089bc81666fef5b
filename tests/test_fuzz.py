"""Fuzzing the gate: mutated scenarios, --set/--sweep strings, design arguments and corrupted logs.

Every example must end in a valid result or one ArmcosimError line (exit 2), never an internal
error; a damaged log must never pass ``check``. CI runs a bounded profile (about a minute in all);
``ARMCOSIM_FUZZ_EXAMPLES=2000 python -m pytest tests/test_fuzz.py`` runs a longer one."""

from __future__ import annotations

import copy
import json
import math
import os
import re
import sys
from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis", reason="hypothesis is in the test extra: pip install -e '.[test]'")
from hypothesis import HealthCheck, assume, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from armcosim import scenario  # noqa: E402
from armcosim.campaign.runner import parse_sweep  # noqa: E402
from armcosim.cli import _parse_sets, main  # noqa: E402
from armcosim.cosim import master  # noqa: E402
from armcosim.errors import ArmcosimError  # noqa: E402
from armcosim.evaluation.check import run_checks  # noqa: E402
from armcosim.fmus.catalogue import override_problems  # noqa: E402
from armcosim.mcaplog import read_log  # noqa: E402

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

EXAMPLES = int(os.environ.get("ARMCOSIM_FUZZ_EXAMPLES", "0")) or None


def fuzz(examples: int):
    """CI's bounded, repeatable profile, or ARMCOSIM_FUZZ_EXAMPLES random examples per test."""
    return settings(max_examples=EXAMPLES or examples, deadline=None, derandomize=EXAMPLES is None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

BUILTIN = {name: tomllib.loads(scenario.resolve(name).read_text(encoding="utf-8"))
           for name in scenario.builtin_scenarios()}

ODD_VALUES = st.sampled_from([
    "no", "false", "true", "", "%s%n%s", "0.001", "../../x", "plant.theta", "controller", "α", "a" * 300,
    math.nan, math.inf, -math.inf, -1.0, 0.0, 1.5, 1e308, -1e-308, 1e-9, 3, 0, -1, 13, 2**40,
    True, False, [], [1, 2], ["x"], {}, {"kind": "sine"}, {"a": {"b": {"c": {}}}},
])


def paths(value, prefix=()):
    """Every (path, value) in a nested dict/list."""
    yield prefix, value
    if isinstance(value, dict):
        for key, item in value.items():
            yield from paths(item, (*prefix, key))
    elif isinstance(value, list):
        for i, item in enumerate(value):
            yield from paths(item, (*prefix, i))


@st.composite
def mutated_scenario(draw):
    name = draw(st.sampled_from(sorted(BUILTIN)))
    raw = copy.deepcopy(BUILTIN[name])
    for _ in range(draw(st.integers(1, 3))):
        where = draw(st.sampled_from([p for p, _ in paths(raw) if p]))
        parent = raw
        for key in where[:-1]:
            parent = parent[key]
        last = where[-1]
        action = draw(st.sampled_from(["replace", "delete", "typo", "add"]))
        if action == "replace":
            parent[last] = copy.deepcopy(draw(ODD_VALUES))  # a drawn list is shared between examples
        elif action == "delete":
            del parent[last]
        elif action == "typo" and isinstance(last, str):
            parent[last[:-1] + "x" if last else "x"] = parent.pop(last)
        elif action == "add" and isinstance(parent, dict):
            parent[draw(st.sampled_from(["strat", "max_eror", "parametrs", "noise_pds", "compre", "x"]))] = 1
        if not isinstance(raw, dict) or not raw:
            break
    return name, raw


def one_line_error(exc: ArmcosimError) -> None:
    text = str(exc)
    assert text and "\n" not in text and "Traceback" not in text


@fuzz(1500)
@given(mutated_scenario())
def test_a_mutated_scenario_loads_or_says_what_is_wrong_in_one_line(case):
    name, raw = case
    try:
        sc = scenario.parse(raw, "", Path(f"{name}.toml"))
    except ArmcosimError as exc:
        one_line_error(exc)
    else:
        assert sc.steps >= 1 and sc.fmus and math.isfinite(sc.duration)


ASSIGNMENT = st.text(alphabet="plantcoroler.=,-+0123456789eE[]{}\"' truefalsnuTFK_x%", max_size=30)


@fuzz(500)
@given(st.lists(ASSIGNMENT, max_size=3), st.lists(ASSIGNMENT, max_size=2))
def test_set_and_sweep_strings_parse_or_say_what_is_wrong(sets, sweeps):
    sc = scenario.load("fig10")
    for parse, items, option in ((_parse_sets, sets, "--set"), (parse_sweep, sweeps, "--sweep")):
        try:
            parsed = parse(items)
        except ArmcosimError as exc:
            one_line_error(exc)
            continue
        overrides = parsed if option == "--set" else {k: v[0] for k, v in parsed.items()}
        for problem in override_problems(sc.fmus, overrides, option):
            assert isinstance(problem, str) and "\n" not in problem


NUMBER_TEXT = st.sampled_from(["1.2", "7.232", "10", "0", "-1", "nan", "inf", "1e-7", "1e-6", "5", "0.01", "100",
                               "1e4", "1e6", "2e6", "0.2", "1", "x"])


@fuzz(60)
@given(st.dictionaries(st.sampled_from(["--m", "--b", "--k", "--gamma2", "--nf", "--seed"]), NUMBER_TEXT, max_size=3),
       st.sampled_from([[], ["--ratios", "0.2", "0.2", "0.2"], ["--ratios", "0.1", "0.5", "0.5"],
                        ["--desired", "0.24", "1.4", "2"], ["--ratios", "0", "1", "1"]]),
       st.sampled_from(["paper", "none", "youla", "synthesize"]), st.sampled_from(["pac", "optimal"]))
def test_design_arguments_design_or_refuse_in_one_line(tmp_path, capsys, options, shape, regulator, feedforward):
    capsys.readouterr()  # nothing of an earlier example
    out = tmp_path / "d.json"
    out.unlink(missing_ok=True)
    argv = ["design", "--regulator", regulator, "--feedforward", feedforward, "--lqg", "optimal",
            "--timeout", "3", "-o", str(out), *shape]
    for key, value in options.items():
        argv += [key, value]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse: a value that is not a number at all
        err = capsys.readouterr().err.strip()
        assert exc.code == 2 and err.startswith("armcosim: error: argument ") and "\n" not in err
        assert err.endswith("(see 'armcosim design --help')")
        return
    err = capsys.readouterr().err.strip()
    assert code in (0, 2), err
    if code == 0:
        d = json.loads(out.read_text())
        assert all(math.isfinite(d[key]) for key in ("mu1", "gamma1", "mu2", "hinf_z1w1")) and d["stable"]
    else:
        assert err.startswith("armcosim: error: ") and "\n" not in err and not out.exists()


@pytest.fixture(scope="module")
def small_log(fmu_dir, tmp_path_factory):
    from loop_scenario import write_loop

    folder = tmp_path_factory.mktemp("fuzzlog")
    result = master.run(scenario.load(write_loop(folder, duration=2.0)), folder, fmu_dir)
    assert all(c.passed for c in run_checks(read_log(result.log_path)))
    return result.log_path.read_bytes()


@fuzz(400)
@given(st.data())
def test_a_corrupted_or_truncated_log_never_passes_check(small_log, tmp_path, data):
    buf = bytearray(small_log)
    if data.draw(st.booleans()):
        for _ in range(data.draw(st.integers(1, 3))):
            pos = data.draw(st.integers(0, len(buf) - 1))
            buf[pos] ^= 1 << data.draw(st.integers(0, 7))
    else:
        buf = buf[:data.draw(st.integers(0, len(buf) - 1))]
    assume(bytes(buf) != small_log)  # two flips of one bit undo each other
    path = tmp_path / "c.mcap"
    path.write_bytes(bytes(buf))
    try:
        log = read_log(path)
    except ArmcosimError as exc:  # not an MCAP file at all: `check` turns this into a failed check
        one_line_error(exc)
        return
    results = run_checks(log)
    assert not all(r.passed for r in results)
    assert not next(r for r in results if r.name == "log integrity").passed


def test_a_channel_record_whose_topic_lost_its_slash_is_named_not_a_crash(small_log, tmp_path):
    """Found by the fuzz test above: one flipped bit made the first /controller record
    '.controller', and every check that splits 'topic.field' at its dot raised a KeyError. Now the
    channel is left out, named, and the checks judge the rest: the log fails, with one message."""
    at = small_log.index(b"/controller")
    bad = bytearray(small_log)
    bad[at] ^= ord("/") ^ ord(".")
    path = tmp_path / "c.mcap"
    path.write_bytes(bytes(bad))
    log = read_log(path)
    assert "controller" not in log.topics and ".controller" not in log.topics
    assert any("topic '.controller' is not one armcosim writes" in p for p in log.problems), log.problems
    results = run_checks(log)
    integrity = next(r for r in results if r.name == "log integrity")
    assert not integrity.passed and "'.controller'" in integrity.message



def test_a_scenario_attachment_that_is_no_utf8_is_a_failed_check_not_a_crash(small_log, tmp_path):
    """Found by the fuzz test above: one flipped bit at the start of the scenario's TOML made its
    bytes no UTF-8, and the checks raised UnicodeDecodeError reading the scenario back. Now the
    log has no scenario to judge by, and fails its integrity check."""
    at = small_log.index(b'\nname = "')
    bad = bytearray(small_log)
    bad[at] ^= 0x80  # the TOML's first byte, '\n' (0x0a), becomes 0x8a: no UTF-8 character starts so
    log = read_log_bytes(bytes(bad), tmp_path / "utf8.mcap")
    results = run_checks(log)
    assert not next(r for r in results if r.name == "log integrity").passed
    assert not all(r.passed for r in results)


def test_a_base_scenario_attachment_that_is_no_utf8_is_a_failed_check_not_a_crash(fmu_dir, tmp_path):
    """The same for the base a scenario builds on (Fig. 12's): its bytes are decoded too."""
    from armcosim.mcaplog.reader import BASE_ATTACHMENT

    sc = scenario.with_duration(scenario.load("fig12_proposed"), 0.5)
    data = master.run(sc, tmp_path, fmu_dir).log_path.read_bytes()
    base = next(raw for name, raw in read_log(tmp_path / "fig12_proposed.mcap").attachments.items()
                if name.startswith(BASE_ATTACHMENT))
    bad = bytearray(data)
    bad[data.index(base)] ^= 0x80  # the base's first byte: no UTF-8 character starts with it
    log = read_log_bytes(bytes(bad), tmp_path / "base.mcap")
    results = run_checks(log)
    assert not next(r for r in results if r.name == "log integrity").passed
    assert not all(r.passed for r in results)

def test_a_damaged_chunk_is_left_out_and_named(small_log, tmp_path):
    """The chunk CRC guards logs whose footer is gone too (a killed run): no altered value is read."""
    good = read_log_bytes(small_log, tmp_path / "good.mcap")
    name = small_log.index(b"\x03\x00\x00\x00lz4")  # the first chunk's compression field
    for where in (name + 4 + 3 + 8 + 500, name - 4):  # a byte of its records; its CRC field
        bad = bytearray(small_log[:-200])  # no footer: the section CRCs cannot help
        bad[where] ^= 0xFF
        log = read_log_bytes(bytes(bad), tmp_path / "bad.mcap")
        assert any(p.startswith("chunk 1 (") and "left out" in p for p in log.problems), log.problems
        assert log.topics["plant"]["theta"].size == good.topics["plant"]["theta"].size - 1000


def test_a_schema_that_no_longer_fits_its_messages_is_a_failed_check_not_a_crash(small_log, tmp_path):
    """Found by the long profile: a flipped bit merged two field names of a schema, the channel's
    messages no longer fitted it and the error expression met arrays of different lengths."""
    bad = bytearray(small_log)
    newline = small_log.index(b"\nfloat64 ")
    bad[newline] ^= 0x02  # '\n' -> '\x08': two fields become one
    log = read_log_bytes(bytes(bad), tmp_path / "schema.mcap")
    assert any("its schema says" in p for p in log.problems), log.problems
    results = run_checks(log)
    assert not next(r for r in results if r.name == "log integrity").passed
    assert not all(r.passed for r in results)


def read_log_bytes(data: bytes, path: Path):
    path.write_bytes(data)
    return read_log(path)


def test_check_exits_1_with_junit_on_a_damaged_log(small_log, tmp_path, capsys):
    bad = bytearray(small_log)
    bad[len(bad) // 2] ^= 0x10
    path, junit = tmp_path / "d.mcap", tmp_path / "d.xml"
    path.write_bytes(bytes(bad))
    assert main(["check", str(path), "--junit", str(junit)]) == 1
    # a log that cannot be trusted is a JUnit error (the test could not run), not a failure
    assert re.search(r'name="log integrity" time="[\d.]+"><error', junit.read_text())
    path.write_bytes(small_log[:-1])  # one byte short: no closing magic
    assert main(["check", str(path)]) == 1
    assert "FAIL  log integrity: the file ends before its footer" in capsys.readouterr().out
