"""A scenario as an SSP archive for other masters (``ssp_export``: ``write_ssp``) and an archive
back into a scenario (``ssp_import``: ``load_ssp``); each is loaded when asked for."""

__all__ = ["PARAMETER_SET", "SspExport", "load_ssp", "write_ssp"]


def __getattr__(name: str):
    if name in ("PARAMETER_SET", "SspExport", "write_ssp"):
        from . import ssp_export

        return getattr(ssp_export, name)
    if name == "load_ssp":
        from .ssp_import import load_ssp

        return load_ssp
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
