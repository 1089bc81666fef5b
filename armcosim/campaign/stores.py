"""Where a campaign's logs go when ``--store`` is given: any fsspec URL (``s3://bucket/runs``,
``file:///shared/runs``) or a plain folder. A store on the worker's own file system is written in
place, as ``-o`` is; any other store gets each log whole or not at all (a temporary name, then a
move). The table's ``log`` column holds the address ``url`` gives.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import ArmcosimError


def local_folder(store: str) -> str | None:
    """The folder of a store on this machine's file system (a path or a file:// URL), else None."""
    import fsspec
    from fsspec.implementations.local import LocalFileSystem

    fs, root = fsspec.core.url_to_fs(store)
    return root if isinstance(fs, LocalFileSystem) else None


def url(store: str, name: str) -> str:
    """The address of the log ``name`` in the store ``store``: a path for a plain folder, else a URL."""
    import fsspec

    if "://" in store:
        return f"{store.rstrip('/')}/{name}"
    return f"{fsspec.core.url_to_fs(store)[1].rstrip('/')}/{name}"


def write(store: str, name: str, data: bytes) -> str:
    """Write a log into the storage URL ``store`` (any fsspec URL), whole or not at all (a
    temporary name, then a move); the address it now has."""
    import fsspec

    fs, root = fsspec.core.url_to_fs(store)
    target = f"{root.rstrip('/')}/{name}"
    fs.pipe_file(target + ".part", data)
    fs.mv(target + ".part", target)
    return url(store, name)


# fsspec file systems whose files live in the process that writes them: a worker's logs there
# are gone when it exits, so the table would point at nothing
EPHEMERAL = ("memory", "cached", "simplecache", "filecache", "blockcache")


def checked(store: str) -> str:
    """The store's folder, made if missing; one line when it cannot be (a bad URL, no access, an
    empty or relative file:// URL, a store whose files die with the worker). A plain path comes
    back absolute: a worker resolves no path against a folder of its own."""
    import fsspec

    if not isinstance(store, str) or not store.strip():
        raise ArmcosimError("--store: give a folder or a URL (s3://bucket/runs, file:///shared/runs), not ''")
    protocol = store.split("://", 1)[0].lower() if "://" in store else ""
    if protocol in EPHEMERAL:
        raise ArmcosimError(f"--store {store}: a {protocol}:// store lives in each worker's memory, so its logs "
                            "would be gone when the workers exit; give a folder or a shared URL (s3://, file://)")
    if protocol == "file" and not store.split("://", 1)[1].startswith("/"):
        raise ArmcosimError(f"--store {store}: a file:// URL needs an absolute path (file:///shared/runs)")
    try:
        fs, root = fsspec.core.url_to_fs(store)
        fs.makedirs(root, exist_ok=True)
    except (OSError, ValueError, ImportError) as exc:
        raise ArmcosimError(f"--store {store}: cannot be written ({type(exc).__name__}: {exc})") from None
    return store if "://" in store else str(Path(store).resolve())


def holds(address: str) -> bool:
    """Whether a log in a store (written by ``write`` or in place) is there and not empty."""
    import fsspec

    fs, path = fsspec.core.url_to_fs(address)
    try:
        return fs.size(path) > 0
    except (FileNotFoundError, OSError):
        return False
