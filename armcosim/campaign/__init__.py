"""Campaigns: sweeps and Monte Carlo runs on a local pool or Dask (``runner``), what a worker is
sent (``shipping``), where ``--store`` logs go (``stores``), how a campaign stops (``signals``),
what it sets on Dask workers while it runs (``dask_workers``), its record of finished runs
(``journal``) and the malloc thresholds its workers run with (``malloc_thresholds``).

``run_campaign`` is the package's face (``from armcosim.campaign import run_campaign``); it is
loaded when asked for, so that importing one of the helpers does not load the runner."""

__all__ = ["run_campaign"]


def __getattr__(name: str):
    if name == "run_campaign":
        from .runner import run_campaign

        return run_campaign
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
