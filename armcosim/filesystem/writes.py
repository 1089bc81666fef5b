"""Artefacts written whole or not at all: each goes to a temporary name beside its target and is
renamed over it when complete, so a full disk or a crash never leaves a truncated JSON, PNG, CSV,
XML or FMU where a user (or CI) would take it for a good one."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def replacing(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces ``path``, on failure it is removed.

    A target that exists and is not a regular file (``/dev/stdout``, a pipe) is written in place:
    renaming over a device would replace the device. An OSError names the target."""
    path = Path(path)
    if path.exists() and not path.is_file():
        try:
            yield path
        except OSError as exc:
            raise _naming(exc, path) from None
        return
    tmp = path.with_name(f".{path.name}.{os.getpid()}.part")
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(exc, OSError):
            raise _naming(exc, path) from None
        raise


def _naming(exc: OSError, path: Path) -> OSError:
    """The same error with the target's name (not the temporary one's, nor none)."""
    return type(exc)(exc.errno, exc.strerror or str(exc), str(path)) if exc.errno else exc


def write_bytes(path: str | Path, data: bytes) -> Path:
    """Write a file whole or not at all: a temporary name, renamed into place."""
    with replacing(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | Path, text: str) -> Path:
    """Write a UTF-8 text file whole or not at all."""
    return write_bytes(path, text.encode("utf-8"))
