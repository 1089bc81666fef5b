"""What a process computes once per file (issue 28: a campaign's worker asked the same at every
run) is computed again the moment the file changes: a digest, an FMU's model description."""

from __future__ import annotations

import hashlib
import os
import shutil

from armcosim.cosim.fmu_instance import model_description
from armcosim.provenance import digest_of, sha256


def test_a_digest_follows_its_files_content(tmp_path):
    a, b = tmp_path / "a.c", tmp_path / "b.c"
    a.write_bytes(b"int x;")
    b.write_bytes(b"int y;")
    first = digest_of([(b"a", a), (b"b", b)], b"salt")
    assert first == hashlib.sha256(b"salt" + b"a" + b"int x;" + b"b" + b"int y;").hexdigest()
    assert digest_of([(b"a", a), (b"b", b)], b"salt") == first
    a.write_bytes(b"int z;")  # same size: the modification time tells
    os.utime(a, ns=(a.stat().st_atime_ns, a.stat().st_mtime_ns + 1_000_000))
    assert digest_of([(b"a", a), (b"b", b)], b"salt") == hashlib.sha256(
        b"salt" + b"a" + b"int z;" + b"b" + b"int y;").hexdigest()
    assert sha256(b) == hashlib.sha256(b"int y;").hexdigest()


def test_an_fmu_rebuilt_at_the_same_path_is_read_again(tmp_path, fmu_dir, natives):
    fmu = tmp_path / "model.fmu"
    shutil.copyfile(fmu_dir / "ArmPlant.fmu", fmu)
    assert model_description(fmu, "plant").modelName == "ArmPlant"
    shutil.copyfile(fmu_dir / "ArmController.fmu", fmu)
    assert model_description(fmu, "controller").modelName == "ArmController"
