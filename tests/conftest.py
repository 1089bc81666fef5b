"""Shared fixtures: the FMUs are built once per test session into a temporary folder.

That folder is also the session's user FMU folder (``ARMCOSIM_FMUS``): a test that runs without
``--fmus`` uses it, and never builds into the real user cache."""

from __future__ import annotations

import os

import pytest

from armcosim.builder.pythonfmu import FMUS, build_all, fmu_file
from armcosim.errors import ArmcosimError


@pytest.fixture(scope="session", autouse=True)
def user_fmu_folder(tmp_path_factory):
    """The session's user FMU folder, inside pytest's temporary folder (which the cluster tests
    hide from their workers, so an FMU they find must have been shipped)."""
    folder = tmp_path_factory.mktemp("fmus")
    os.environ["ARMCOSIM_FMUS"] = str(folder)
    return folder


@pytest.fixture(scope="session")
def fmu_dir(user_fmu_folder):
    build_all(user_fmu_folder, progress=lambda s: None)
    return user_fmu_folder


@pytest.fixture(scope="session")
def natives(fmu_dir):
    """The native kind of every FMU, built into fmu_dir/native/ (skipped, saying why, without a C
    compiler: .ci/run installs one)."""
    from armcosim.builder.native import build_natives, compiler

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
        if "armcosim.filesystem.scratch" in sys.modules:
            sys.modules["armcosim.filesystem.scratch"].remove()
        os._exit(_STATUS["code"])
