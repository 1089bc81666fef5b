"""What a campaign sets on the Dask workers while its runs go on there, and puts back after.

A cluster that is already up (``dask worker`` processes a user started) runs each task as Dask
starts its workers: with the sampling profiler on and, under a nanny, with glibc's malloc
thresholds fixed. Both cost every run CPU; a campaign turns them off on every worker, one that
joins meanwhile included, and back on when the last campaign on that worker is done."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from . import malloc_thresholds

PROFILER_CALLBACKS = ("profile", "profile-cycle")  # a Dask worker's sampling profiler (a stack walk every 10 ms)


def _settings_plugin(token: str):
    """A Dask worker plugin for the campaign ``token``:

    * the worker's sampling profiler stopped: it cost the runs about 32 ms of CPU each (issue
      28), and its record (the dashboard's profile page) means little for short runs of compiled
      code;
    * glibc's malloc thresholds widened where the nanny's environment fixed them
      (``malloc_thresholds``: 35-50 % of a run's CPU).

    Counted per worker, so that two campaigns on one cluster put things back only when both are done."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class CampaignSettings(WorkerPlugin):
        name = f"armcosim-campaign-{token}"

        def setup(self, worker) -> None:
            # taken out of the worker's callbacks, not only stopped: a worker that joins is set up
            # before it starts its callbacks, and would start the profiler again
            held = worker.__dict__.setdefault("_armcosim_campaigns", {"campaigns": 0, "taken": {}})
            if held["campaigns"] == 0:
                held["taken"] = {k: worker.periodic_callbacks.pop(k) for k in PROFILER_CALLBACKS
                                 if k in worker.periodic_callbacks}
                for pc in held["taken"].values():
                    pc.stop()
                malloc_thresholds.widen()
            held["campaigns"] += 1

        def teardown(self, worker) -> None:
            held = worker.__dict__.get("_armcosim_campaigns")
            if not held or held["campaigns"] == 0:
                return
            held["campaigns"] -= 1
            if held["campaigns"] == 0:
                worker.periodic_callbacks.update(held["taken"])
                for pc in held["taken"].values():
                    pc.start()
                held["taken"] = {}
                malloc_thresholds.restore()

    return CampaignSettings()


@contextlib.contextmanager
def campaign_settings(client, token: str) -> Iterator[None]:
    """The workers set for the campaign ``token`` while it runs (see ``_settings_plugin``); a
    worker that joins meanwhile gets the plugin too. A cluster that refuses plugins runs as it is."""
    plugin = _settings_plugin(token)
    try:
        client.register_plugin(plugin)
    except Exception:  # noqa: BLE001 - e.g. a scheduler that does not allow it: the runs go on as they are
        yield
        return
    try:
        yield
    finally:
        # a lost scheduler takes no message (and asking made the client wait 10 s to reconnect,
        # then log an error); its workers are gone or will join another scheduler, plugin-free
        if getattr(client, "status", "running") == "running":
            with contextlib.suppress(Exception):
                client.unregister_worker_plugin(plugin.name)
