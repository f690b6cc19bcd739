"""Atomic file replacement: after any crash (``kill -9``) a file is either the old or the new one.

The new content goes to a temporary file in the target's directory (``.{name}.{random}.tmp``),
is flushed and ``fsync``-ed, renamed onto the target with :func:`os.replace` (atomic on POSIX
within one file system), and finally the directory itself is ``fsync``-ed so that the rename
survives a power loss. Readers never see a half-written target; at worst a stray ``.*.tmp``
file is left behind, which every reader of this package ignores.
"""

from __future__ import annotations

import contextlib
import functools
import os
import secrets
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

__all__ = ["atomic_path", "atomic_write_bytes", "atomic_write_text", "fsync_directory",
           "linux_libc"]


@functools.cache
def linux_libc(name: str) -> Any | None:
    """The C library's function ``name`` through :mod:`ctypes` on Linux (``syncfs``,
    ``sync_file_range``), or None: another system, or a C library without it."""
    if not sys.platform.startswith("linux"):
        return None
    import ctypes  # only here: a few ms of import that a run without snapshots need not pay

    try:
        return getattr(ctypes.CDLL(None, use_errno=True), name, None)
    except OSError:  # pragma: no cover - no loadable C library
        return None


def fsync_directory(directory: str | os.PathLike[str]) -> None:
    """``fsync`` a directory so that renames and unlinks in it are durable.

    A no-op on platforms that cannot open a directory (Windows).
    """
    flags = os.O_RDONLY | getattr(os, "O_DIRECTORY", 0)
    try:
        fd = os.open(directory, flags)
    except (PermissionError, IsADirectoryError):  # Windows cannot open directories
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _create_temporary(path: Path) -> tuple[int, Path]:
    """Create an empty, new temporary file next to ``path``; return its descriptor and path."""
    while True:
        tmp = path.with_name(f".{path.name}.{secrets.token_hex(6)}.tmp")
        try:
            # 0o666 and the process umask give the same mode as an ordinary open(path, "w").
            fd = os.open(
                tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666
            )
        except FileExistsError:  # pragma: no cover - 48 random bits collided
            continue
        return fd, tmp


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on normal exit move it onto ``path`` atomically.

    For writers that insist on opening a file name themselves (VTK). The temporary file exists
    (empty) when the block starts; the block must leave the complete content in it. On an
    exception the temporary file is removed and ``path`` is untouched.

    Parameters
    ----------
    path : path-like
        The target; its directory must exist.
    """
    target = Path(path)
    fd, tmp = _create_temporary(target)
    os.close(fd)
    try:
        yield tmp
        # The writer closed the file but need not have synced it.
        fd = os.open(tmp, os.O_RDONLY | getattr(os, "O_BINARY", 0))
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    fsync_directory(target.parent)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Replace ``path`` by ``data`` atomically (see the module docstring).

    Parameters
    ----------
    path : path-like
        The target file; its directory must exist.
    data : bytes
        The complete new content.
    """
    target = Path(path)
    fd, tmp = _create_temporary(target)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    fsync_directory(target.parent)


def atomic_write_text(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> None:
    """Replace ``path`` by ``text`` atomically; written with ``\\n`` line ends, no translation."""
    atomic_write_bytes(path, text.encode(encoding))
