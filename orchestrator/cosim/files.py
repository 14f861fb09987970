"""Atomic file writes: nothing a user computed is left half written.

Every result file of the orchestrator (CSV, JSON, HTML, PNG) goes through
:func:`atomic_write`: the content is written to a temporary file in the
target folder and moved into place with ``os.replace``; on any failure the
temporary file is removed and the old file, if any, is untouched.
"""

from __future__ import annotations

import math
import os
import tempfile

__all__ = ["atomic_write", "atomic_write_text"]


def atomic_write(path, write, suffix=""):
    """Create ``path`` atomically: ``write(tmp_path)`` fills a temporary
    file in the same folder (created if needed), which then replaces
    ``path``.  The file gets the usual permissions (umask), not mkstemp's
    0600.  Returns the path."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=suffix)
    os.close(fd)
    try:
        write(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_write_text(path, text, encoding="utf-8"):
    """Write ``text`` to ``path`` atomically (newlines as given)."""
    def write(tmp):
        with open(tmp, "w", encoding=encoding, newline="") as fh:
            fh.write(text)
    return atomic_write(path, write)


def jsonable(x):
    """Plain JSON types (numpy scalars/arrays -> floats/lists, NaN/inf -> None)."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if hasattr(x, "tolist"):
        return jsonable(x.tolist())
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    return x
