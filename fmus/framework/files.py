"""Atomic file writes: nothing a user computed is left half written.

:func:`atomic_write` has ``write(tmp_path)`` fill a temporary file in the
target folder and then moves it into place with ``os.replace`` (atomic on
one file system); on any failure the temporary file is removed and the old
file, if any, is untouched.

The temporary file is created with ``os.open(..., O_CREAT | O_EXCL, mode)``
rather than ``tempfile.mkstemp``: mkstemp always creates mode 0o600, which
would leave every result file unreadable for other users, while ``os.open``
lets the kernel apply the process umask, so a result file gets the usual
``0o644 & ~umask`` without reading the umask (``os.umask`` changes a
process-wide setting and races with other threads).

This module is the lowest layer of the project (``fmus`` never imports
``orchestrator``), so both the FMU tooling and the orchestrator use it.
"""

from __future__ import annotations

import os
import secrets
from typing import Callable

__all__ = ["FILE_MODE", "atomic_write", "atomic_write_bytes", "atomic_write_text"]

#: Permissions requested for a result file; the umask is applied on top.
FILE_MODE = 0o644

#: Attempts at a fresh temporary name before giving up (names are 64 random
#: bits, so a second attempt is already practically never needed).
_ATTEMPTS = 100


def _create_temporary(folder: str, name: str, suffix: str, mode: int) -> str:
    """Create an empty, new file ``folder/.name.<random><suffix>`` with
    ``mode & ~umask`` and return its path."""
    for _ in range(_ATTEMPTS):
        tmp = os.path.join(folder, f".{name}.{secrets.token_hex(8)}{suffix}.tmp")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, mode)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp
    raise FileExistsError(f"no free temporary file name in {folder!r}")


def atomic_write(path: str | os.PathLike, write: Callable[[str], object], suffix: str = "",
                 mode: int = FILE_MODE) -> str:
    """Create or replace ``path`` atomically.

    Parameters
    ----------
    path : str or path-like
        The file to write; its folder is created if needed.
    write : callable
        ``write(tmp_path)`` fills the (existing, empty) temporary file, e.g.
        ``fig.savefig`` or a function opening it with ``open(tmp, "w")``.
    suffix : str
        Appended to the temporary name before ``.tmp`` (e.g. ``".png"``).
    mode : int
        Permission bits requested for the file; the process umask is applied.

    Returns
    -------
    str
        ``path`` as a string.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    tmp = _create_temporary(folder, os.path.basename(path), suffix, mode)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> str:
    """Write ``text`` to ``path`` atomically (newlines as given); returns the path."""
    def write(tmp: str) -> None:
        with open(tmp, "w", encoding=encoding, newline="") as fh:
            fh.write(text)
    return atomic_write(path, write)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> str:
    """Write ``data`` to ``path`` atomically; returns the path."""
    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            fh.write(data)
    return atomic_write(path, write)
