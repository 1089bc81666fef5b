"""Campaigns: sweeps and Monte Carlo runs on a local pool or Dask.

``runner`` (``run_campaign``: the campaign's points, resume, its record and tables) drives an
engine, ``local_pool`` or ``on_dask``; both have the workers execute ``runs`` (one run, judged,
its log where it belongs). Beside them: what a Dask worker is sent (``shipping``), where
``--store`` logs go (``stores``), how a campaign stops (``signals``), what it sets on Dask workers
while it runs (``dask_workers``), the malloc thresholds its workers run with
(``malloc_thresholds``), its record of finished runs (``journal``) and its tables (``tables``).

``run_campaign`` is the package's face (``from armcosim.campaign import run_campaign``); it is
loaded when asked for, so that importing one of the helpers does not load the runner."""

__all__ = ["run_campaign"]


def __getattr__(name: str):
    if name == "run_campaign":
        from .runner import run_campaign

        return run_campaign
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
