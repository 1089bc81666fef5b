"""The instance an FMU file asks for: FMI 2.0 (``FmuInstance``) or FMI 3.0 (``Fmu3Instance``), as
its modelDescription says. Apart from both classes, so neither imports the other's version."""

from __future__ import annotations

from pathlib import Path

from .fmu_instance import FmuInstance, model_description


def open_instance(path: str | Path, name: str) -> FmuInstance:
    """An instance of the FMU at ``path``, FMI 2.0 or FMI 3.0 as its modelDescription says."""
    if str(model_description(Path(path), name).fmiVersion).startswith("3."):
        from .fmu3_instance import Fmu3Instance  # here: an FMI 2.0 run loads nothing of FMI 3.0

        return Fmu3Instance(path, name)
    return FmuInstance(path, name)
