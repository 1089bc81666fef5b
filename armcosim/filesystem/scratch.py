"""This process's scratch folder: where it unpacks FMUs and campaign bundles.

One folder per process, ``armcosim-p<PID>-<HOST>-…`` in the temp folder (a path that needs no
percent-encoding in a file URI: pythonfmu FMUs cannot decode one). It is removed when the process
ends (atexit, or ``remove`` from the command's fast exit); a process that could not clean up —
killed, or a Dask worker stopped by a signal — leaves its folder behind, and the next armcosim
process on the machine removes every such folder whose process is gone. Only folders of this host
name are swept: a container that shares the temp folder has a PID space (and a host name) of its
own, where a live process may look gone from here.
"""

from __future__ import annotations

import atexit
import os
import platform
import re
import shutil
import tempfile
from pathlib import Path

from ..errors import ArmcosimError

# characters a path may hold and still be its own file URI: pythonfmu's fmi2Instantiate decodes no
# percent-escape but %20 and crashes its host on any other (TMPDIR=/tmp/ci@2 was a segfault)
_URI_SAFE = re.compile(r"[A-Za-z0-9/._-]+")
_OWNED = re.compile(r"armcosim-p(\d+)-([A-Za-z0-9]*)-[A-Za-z0-9_]+")
_FOLDER: list[Path] = []  # this process's folder, once made
_CLEANUPS: list = []  # what else forgets the folder's contents when it goes (the unpack caches)


def root() -> str:
    """A temp folder whose path needs no percent-encoding: the temp folder, else /tmp or /var/tmp;
    an error naming TMPDIR when none of them will do."""
    for candidate in (tempfile.gettempdir(), "/tmp", "/var/tmp"):
        path = os.path.abspath(candidate)
        if _URI_SAFE.fullmatch(path) and os.path.isdir(path) and os.access(path, os.W_OK):
            return path
    raise ArmcosimError(f"no folder to unpack FMUs into: the temp folder {tempfile.gettempdir()!r} needs "
                        "percent-encoding in a file URI, which pythonfmu FMUs cannot decode; set TMPDIR to a "
                        "path of letters, digits, '/', '.', '_' and '-'")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _host() -> str:
    """The host name (gethostname's, without importing socket at every process's start)."""
    return re.sub(r"[^A-Za-z0-9]", "", platform.node())[:40]


def sweep(where: str) -> list[Path]:
    """Remove the scratch folders in ``where`` of this host whose process is gone; the ones removed."""
    removed, host = [], _host()
    for entry in Path(where).iterdir():
        m = _OWNED.fullmatch(entry.name)
        if (m and m.group(2) == host and int(m.group(1)) != os.getpid() and not _alive(int(m.group(1)))
                and entry.is_dir()):
            shutil.rmtree(entry, ignore_errors=True)
            removed.append(entry)
    return removed


def folder() -> Path:
    """This process's scratch folder, made (and the machine's stale ones swept) the first time."""
    if not _FOLDER:
        where = root()
        sweep(where)
        _FOLDER.append(Path(tempfile.mkdtemp(prefix=f"armcosim-p{os.getpid()}-{_host()}-", dir=where)))
    return _FOLDER[0]


def on_remove(forget) -> None:
    """Call ``forget()`` when the folder is removed (a cache of what was unpacked into it)."""
    _CLEANUPS.append(forget)


@atexit.register
def remove() -> None:
    """Remove this process's scratch folder and forget what was unpacked into it."""
    for forget in _CLEANUPS:
        forget()
    for path in _FOLDER:
        shutil.rmtree(path, ignore_errors=True)
    _FOLDER.clear()
