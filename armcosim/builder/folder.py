"""Where the built FMUs live when no folder is named: one per user and armcosim version.

``run``, ``ssp``, ``campaign`` and ``report`` build what is missing or stale there once, and a run
in any other folder reuses it (a folder relative to the current one rebuilt everything, 13.7 s, in
each new folder). ``--fmus`` or ``ARMCOSIM_FMUS`` name another one. Whether an FMU is stale is
told by the digest of its sources (and, for the native kind, of the compiler flags) stored in it,
so one folder per version keeps two installed versions from rebuilding each other's FMUs.

Builds into one folder are serialised by a lock file in it: two processes that find the same FMU
missing build it one after the other (the second finds it fresh), and every FMU is written to a
temporary name and renamed, so nothing half-written is ever seen.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from .. import __version__

ENVIRONMENT = "ARMCOSIM_FMUS"


def default() -> Path:
    """``$ARMCOSIM_FMUS``, else ``fmus-<version>`` in the user's cache folder (platformdirs)."""
    if os.environ.get(ENVIRONMENT):
        return Path(os.environ[ENVIRONMENT]).expanduser()
    import platformdirs

    return platformdirs.user_cache_path("armcosim") / f"fmus-{__version__}"


def chosen(folder: str | os.PathLike | None) -> Path:
    """The FMU folder to use: ``folder`` when given, else :func:`default`."""
    return Path(folder) if folder not in (None, "") else default()


@contextlib.contextmanager
def locked(folder: str | os.PathLike) -> Iterator[Path]:
    """Hold ``folder``'s build lock (made with the folder if missing) while building into it.

    An advisory ``flock``: released by the kernel when the process dies, so a killed build never
    leaves the folder locked. Where there is no ``fcntl`` (Windows) nothing is locked."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:
        yield folder
        return
    with open(folder / ".build.lock", "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield folder
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
