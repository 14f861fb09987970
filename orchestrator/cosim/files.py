"""Result files of the orchestrator: atomic writes and plain JSON values.

Every result file (CSV, JSON, HTML, PNG) goes through :func:`atomic_write`
or :func:`atomic_write_text`, implemented once in
:mod:`fmus.framework.files` (the lowest layer, which the FMU tooling uses
too): a temporary file in the target folder moved into place with
``os.replace``, permissions ``0o644 & ~umask``.  :func:`jsonable` turns
numpy values into the plain types ``json`` writes.
"""

from __future__ import annotations

import math

from fmus.framework.files import atomic_write, atomic_write_bytes, atomic_write_text

__all__ = ["atomic_write", "atomic_write_bytes", "atomic_write_text", "jsonable"]


def jsonable(x: object) -> object:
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
