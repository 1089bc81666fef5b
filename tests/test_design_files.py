"""One grammar for the design file: both kinds of the controller FMU read the same corpus of valid
and invalid files (strict JSON in UTF-8, one set of shape and range rules), accept and refuse the
same ones and, where they accept, hold the same gains. The C reader took a NUL byte as 0 and
'+1', '01', '.5', '1.', '\\x' and `K3: [4]`, refused '\\u' escapes and numbers over 63 characters; the
Python one took "1.5" and true as numbers: 449 of 3001 mutants were judged differently."""

from __future__ import annotations

import json

import pytest

from armcosim.cosim.fmu_instance import FmuInstance
from armcosim.cosim.instance import FmuCallError
from armcosim.errors import ArmcosimError

GOOD = {"gains": {"K1": [[-966.6743, -42.4026]], "L": [[39.3831], [778.6601]], "K2": [[966.6743, 42.4026]],
                  "K3": 4.0, "Af": [[-348.7, 47.6, 119.6], [-151.9, 12.1, 259.8], [-532.0, 32.9, 65.0]],
                  "Bf": [[-4643.4], [-3204.9], [-6373.7]], "Cf": [[394.3, 77.6, 215.1]]},
        "plant": {"m": 1.2, "b": 7.232, "k": 10.0}, "desired": {"md": 0.24, "bd": 1.4464, "kd": 2.0}}
TEXT = json.dumps(GOOD)


def _swap(old: str, new: str) -> bytes:
    assert old in TEXT, old
    return TEXT.replace(old, new, 1).encode()


# (name, file bytes, accepted)
CORPUS = [
    ("as written", TEXT.encode(), True),
    ("flat vectors", _swap('[[-966.6743, -42.4026]]', "[-966.6743, -42.4026]"), True),
    ("exponent", _swap("4.0", "4e0"), True),
    ("negative zero", _swap('"k": 10.0', '"k": 1e1'), True),
    ("a key escaped", _swap('"K3"', '"\\u004b3"'), True),
    ("a long number", _swap("4.0", "4." + "0" * 80), True),
    ("unknown keys", _swap('"plant"', '"note": "a \\u00e9 \\n", "plant"'), True),
    ("repeated key: the last", _swap('"K3": 4.0', '"K3": 99.0, "K3": 4.0'), True),
    ("whitespace", TEXT.replace(", ", " ,\n\t ").encode(), True),
    ("NaN", _swap("4.0", "NaN"), False),
    ("Infinity", _swap("4.0", "Infinity"), False),
    ("plus sign", _swap("4.0", "+4.0"), False),
    ("leading zero", _swap("4.0", "04.0"), False),
    ("bare fraction", _swap("4.0", ".5"), False),
    ("trailing point", _swap("4.0", "4."), False),
    ("NUL for a number", _swap("4.0", "\0"), False),
    ("NUL after a number", _swap("4.0", "4.0\0"), False),
    ("bad escape", _swap('"plant"', '"no\\xte": 1, "plant"'), False),
    ("short unicode escape", _swap('"plant"', '"no\\u12": 1, "plant"'), False),
    ("string for a number", _swap("4.0", '"4.0"'), False),
    ("true for a number", _swap('"m": 1.2', '"m": true'), False),
    ("K3 as a list", _swap("4.0", "[4.0]"), False),
    ("nested Af row", _swap("[-348.7, 47.6, 119.6]", "[[-348.7], 47.6, 119.6]"), False),
    ("plant not a table", _swap('{"m": 1.2, "b": 7.232, "k": 10.0}', "[1.2, 7.232, 10.0]"), False),
    ("not UTF-8", _swap('"plant"', '"n\u00e9": 1, "plant"').replace("\u00e9".encode(), b"\xe9"), False),
    ("overlong UTF-8", _swap('"plant"', '"nX": 1, "plant"').replace(b"X", b"\xc1\xa9"), False),
    ("trailing text", TEXT.encode() + b" x", False),
    ("too deep", _swap('"plant"', '"deep": ' + "[" * 70 + "]" * 70 + ', "plant"'), False),
    ("deep but within", _swap('"plant"', '"deep": ' + "[" * 60 + "]" * 60 + ', "plant"'), True),
    ("K1 of three", _swap("[[-966.6743, -42.4026]]", "[[-966.6743, -42.4026, 1.0]]"), False),
    ("Af not square", _swap("[-348.7, 47.6, 119.6]", "[-348.7, 47.6]"), False),
    ("Af of 13 rows", json.dumps({**GOOD, "gains": {**GOOD["gains"], "Af": [[-1.0] * 13] * 13,
                                                    "Bf": [[1.0]] * 13, "Cf": [[0.0] * 13]}}).encode(), False),
    ("no gains", json.dumps({"plant": GOOD["plant"]}).encode(), False),
    ("not an object", b"[1, 2]", False),
    ("empty", b"", False),
]
READ_BACK = ["K1[1]", "K1[2]", "L[1]", "L[2]", "K2[1]", "K2[2]", "K3", "Af[2,3]", "Bf[3]", "Cf[1]", "m", "kd"]


def _verdict(fmu, path):
    """(accepted, gains read back) of one controller FMU given ``design_file = path``."""
    inst = FmuInstance(fmu, "c")
    try:
        inst.set_start({"design_file": str(path)})
        inst.initialise(0.0, 1.0)
    except (FmuCallError, ArmcosimError):
        return False, None
    finally:
        values = [inst.get_value(name) for name in READ_BACK] if inst.alive else None
        inst.close()
    return True, values


@pytest.mark.parametrize("name, data, accepted", CORPUS, ids=[c[0] for c in CORPUS])
def test_both_kinds_read_each_design_file_the_same(natives, fmu_dir, tmp_path, name, data, accepted):
    from armcosim.builder.pythonfmu import fmu_file

    path = tmp_path / "design.json"
    path.write_bytes(data)
    python = _verdict(fmu_file(fmu_dir, "ArmController", "python"), path)
    native = _verdict(fmu_file(fmu_dir, "ArmController", "native"), path)
    assert python[0] == native[0] == accepted, (name, python[0], native[0])
    if accepted:
        assert python[1] == native[1]  # the same values, to the bit
        assert python[1][6] == 4.0 and python[1][0] == -966.6743


hypothesis = pytest.importorskip("hypothesis", reason="hypothesis is in the test extra: pip install -e '.[test]'")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

ALPHABET = list(b'0123456789.+-eE[]{},:" \\tnulrfasNIy\x00\xe9\xc3\xa9u')


@st.composite
def mutant(draw) -> bytes:
    """The good file with one to three bytes replaced, inserted or deleted, where JSON's syntax and
    the readers' rules are decided (digits, signs, brackets, quotes, escapes, odd bytes)."""
    data = bytearray(TEXT.encode())
    for _ in range(draw(st.integers(1, 3))):
        at = draw(st.integers(0, len(data) - 1))
        action = draw(st.sampled_from(["replace", "insert", "delete"]))
        byte = draw(st.sampled_from(ALPHABET))
        if action == "replace":
            data[at] = byte
        elif action == "insert":
            data.insert(at, byte)
        else:
            del data[at]
    return bytes(data)


@settings(max_examples=int(__import__("os").environ.get("ARMCOSIM_FUZZ_EXAMPLES", "150")), deadline=None,
          database=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=mutant())
def test_a_mutated_design_file_gets_the_same_verdict_and_values_from_both_kinds(natives, fmu_dir, tmp_path, data):
    from armcosim.builder.pythonfmu import fmu_file

    path = tmp_path / "mutant.json"
    path.write_bytes(data)
    python = _verdict(fmu_file(fmu_dir, "ArmController", "python"), path)
    native = _verdict(fmu_file(fmu_dir, "ArmController", "native"), path)
    assert python[0] == native[0], (data, python[0], native[0])
    if python[0]:
        assert python[1] == native[1], data
