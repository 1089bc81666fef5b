"""Shared fixtures: the FMUs are built once per test session into a temporary folder."""

from __future__ import annotations

import pytest

from armcosim.build import build_all


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    dest = tmp_path_factory.mktemp("fmus")
    build_all(dest, progress=lambda s: None)
    return dest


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
        if "armcosim.cosim.fmu_instance" in sys.modules:
            sys.modules["armcosim.cosim.fmu_instance"].remove_unpacked()
        os._exit(_STATUS["code"])
