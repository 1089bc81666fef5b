"""Shared fixtures: the FMUs are built once per test session into a temporary folder."""

from __future__ import annotations

import pytest

from armcosim.build import build_all


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    dest = tmp_path_factory.mktemp("fmus")
    build_all(dest, progress=lambda s: None)
    return dest
