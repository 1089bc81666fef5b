"""What made a result: armcosim's version and commit, the FMU files' digests, the host and the date.

A log or a report says ``armcosim = 0.1.0`` for every commit of 0.1.0; the commit tells them apart.
It is read without running git: from the checkout an editable install points at (``.git/HEAD``
and the ref it names), else from the ``vcs_info`` pip records for an install from a git URL
(``direct_url.json``). A plain install from an archive has no commit, and says so (None).
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import platform
import time
from pathlib import Path

from . import __version__

PACKAGE = Path(__file__).resolve().parent
_DIGESTS: dict[tuple, str] = {}  # (salt, each file's name, path, mtime and size) -> its SHA-256
MAX_DIGESTS = 256


def _git_commit(checkout: Path) -> str | None:
    """The commit ``checkout``'s HEAD names, read from its files (a worktree's ``.git`` file too)."""
    git = checkout / ".git"
    try:
        if git.is_file():  # a worktree or submodule: "gitdir: PATH"
            git = (checkout / git.read_text().split(":", 1)[1].strip()).resolve()
        head = (git / "HEAD").read_text().strip()
        if not head.startswith("ref: "):
            return head or None  # a detached HEAD is the commit itself
        ref = head[5:]
        common = git / "commondir"
        base = (git / common.read_text().strip()).resolve() if common.is_file() else git
        for root in (git, base):
            if (root / ref).is_file():
                return (root / ref).read_text().strip() or None
        packed = base / "packed-refs"
        if packed.is_file():
            for line in packed.read_text().splitlines():
                if line.endswith(" " + ref):
                    return line.split(" ", 1)[0]
    except (OSError, IndexError):
        return None
    return None


@functools.cache
def commit() -> str | None:
    """armcosim's commit where it was installed from git, else None: the code this process
    imported, so read once per process (every run records it)."""
    found = _git_commit(PACKAGE.parent)
    if found:
        return found
    try:
        from importlib.metadata import PackageNotFoundError, distribution

        text = distribution("armcosim").read_text("direct_url.json")
    except (PackageNotFoundError, OSError):
        return None
    try:
        return json.loads(text or "{}").get("vcs_info", {}).get("commit_id")
    except (json.JSONDecodeError, AttributeError):
        return None


def version_line() -> str:
    """``armcosim 0.1.0 (commit 1a2b3c4d5e6f)``, or without the commit where there is none."""
    found = commit()
    return f"armcosim {__version__}" + (f" (commit {found[:12]})" if found else "")


def digest_of(parts: list[tuple[bytes, Path]], salt: bytes = b"") -> str:
    """SHA-256 (hex) of ``salt`` then each part's name and file content, in order, computed once
    per process while no file's size and modification time (ns) change: whether a built FMU is
    stale, and each FMU file's checksum for a log, are asked at every run, and a campaign's
    worker asks them at each of its runs."""
    key = (salt, tuple((name, str(path), st.st_mtime_ns, st.st_size) for name, path in parts
                       for st in [path.stat()]))
    if key not in _DIGESTS:
        if len(_DIGESTS) >= MAX_DIGESTS:  # a long session of edits: start afresh rather than grow
            _DIGESTS.clear()
        h = hashlib.sha256(salt)
        for name, path in parts:
            h.update(name)
            with open(path, "rb") as fh:
                for block in iter(lambda: fh.read(1 << 20), b""):
                    h.update(block)
        _DIGESTS[key] = h.hexdigest()
    return _DIGESTS[key]


def sha256(path: str | os.PathLike) -> str:
    """The SHA-256 of a file, computed once per process for one (path, size, mtime)."""
    return digest_of([(b"", Path(path).resolve())])


def now_utc() -> str:
    """The time now in UTC, ISO 8601 to the second (``2026-12-17T20:55:29Z``)."""
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())


def host() -> str:
    """The machine's name, recorded in each run (a campaign row says which worker ran it)."""
    return platform.node()  # gethostname's answer, without importing socket at every run's start


_CODE: list[str] = []  # the package's code digest, once per process

CODE_SUFFIXES = (".py", ".c", ".h", ".toml")


def code_digest() -> str:
    """The SHA-256 of armcosim's own code (every .py, .c, .h and .toml file of the package, by
    path): what a campaign compares between its client and each Dask worker. The version string
    is the same for every commit of a release, and a commit says nothing of an edited checkout."""
    if not _CODE:
        h = hashlib.sha256()
        for path in sorted(p for p in PACKAGE.rglob("*") if p.suffix in CODE_SUFFIXES and "__pycache__" not in p.parts):
            h.update(path.relative_to(PACKAGE).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
        _CODE.append(h.hexdigest())
    return _CODE[0]


def identity() -> dict[str, str]:
    """This process's armcosim: its version line and code digest (run on each Dask worker)."""
    return {"line": version_line(), "code": code_digest()}
