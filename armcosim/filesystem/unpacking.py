"""Unpacking an archive (an SSP, an FMU) into a folder: room first, and errors that name both.

A zip bomb or a big archive on a small temp folder used to end in ``No space left on device``
naming no file, after filling the disk. The sizes an archive declares bound what unpacking
writes (zipfile reads no entry past its declared size), so they are compared with the free space
before anything is written.
"""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

from ..errors import ArmcosimError


def _mb(size: int) -> str:
    return f"{size / 1e6:.1f} MB"


def check_room(archive: str | Path, entries: list[zipfile.ZipInfo], dest: str | Path) -> None:
    """An ArmcosimError naming both when ``entries`` unpacked would not fit in ``dest``'s file system."""
    needed = sum(info.file_size for info in entries)
    free = shutil.disk_usage(dest).free
    if needed > free:
        raise ArmcosimError(f"{archive}: unpacks to {_mb(needed)}, and {dest} has {_mb(free)} free (nothing was "
                            "unpacked; set TMPDIR to a folder with more room)")


def unpack_error(archive: str | Path, dest: str | Path, exc: OSError) -> ArmcosimError:
    """An OSError met while unpacking, as one line naming the archive and the folder."""
    return ArmcosimError(f"{archive}: unpacking into {dest}: {exc.strerror or exc}")
