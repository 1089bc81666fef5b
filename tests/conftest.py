"""Shared fixtures: the FMUs are built once per test session into a temporary folder.

That folder is also the session's user FMU folder (``ARMCOSIM_FMUS``): a test that runs without
``--fmus`` uses it, and never builds into the real user cache."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import pytest

from armcosim.build import FMUS, build_all, fmu_file
from armcosim.errors import ArmcosimError


def pytest_configure(config):
    os.environ["ARMCOSIM_FMUS"] = tempfile.mkdtemp(prefix="armcosim-test-fmus-")


@pytest.fixture(scope="session")
def fmu_dir():
    dest = Path(os.environ["ARMCOSIM_FMUS"])
    build_all(dest, progress=lambda s: None)
    return dest


@pytest.fixture(scope="session")
def natives(fmu_dir):
    """The native kind of every FMU, built into fmu_dir/native/ (skipped, saying why, without a C
    compiler: .ci/run installs one)."""
    from armcosim.native_build import build_natives, compiler

    try:
        compiler()
    except ArmcosimError as exc:
        pytest.skip(f"the native FMUs cannot be built here: {exc}")
    return {path.stem: path for path in build_natives(fmu_dir, progress=lambda s: None)}


@pytest.fixture(params=["python", "native"])
def kind_fmus(request, fmu_dir):
    """{model: FMU path} of one kind: the tests that take it run against both kinds."""
    if request.param == "native":
        request.getfixturevalue("natives")
    return {spec.model: fmu_file(fmu_dir, spec.model, request.param) for spec in FMUS}


_STATUS = {}


def pytest_sessionfinish(session, exitstatus):
    _STATUS["code"] = int(exitstatus)


def pytest_unconfigure(config):
    """Leave without the interpreter's finalisation (see armcosim.cli.exit_now): pythonfmu's
    libraries, once loaded in this process, can corrupt the heap while Python shuts down."""
    import os
    import sys

    if "code" in _STATUS and os.environ.get("ARMCOSIM_FULL_EXIT") != "1":
        sys.stdout.flush()
        sys.stderr.flush()
        if "armcosim.scratch" in sys.modules:
            sys.modules["armcosim.scratch"].remove()
        shutil.rmtree(os.environ["ARMCOSIM_FMUS"], ignore_errors=True)
        os._exit(_STATUS["code"])
