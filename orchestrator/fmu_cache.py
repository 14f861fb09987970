"""FMUs built on first use and cached, keyed by their source.

The key hashes every file that goes into an FMU (``fmus/**``: Python, TOML,
C), the Python version and the pythonfmu version, so an edit or an upgrade
rebuilds and an unchanged tree reuses the FMUs.  The cache lives in
``$SHIMMY_CACHE_DIR`` or ``$XDG_CACHE_HOME/shimmy-cosim`` (default
``~/.cache/shimmy-cosim``); a build goes to a temporary folder renamed into
place, so an interrupted build never leaves a half cache entry.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import tempfile
from pathlib import Path

from fmus.framework.build import FMUS_DIR, SPECS, build_all

__all__ = ["source_key", "cache_root", "ensure_fmus"]


def source_key():
    """Hex digest of the FMU sources and build environment."""
    import pythonfmu

    h = hashlib.sha256()
    h.update(sys.version.encode())
    h.update(getattr(pythonfmu, "__version__", "?").encode())
    for path in sorted(FMUS_DIR.rglob("*")):
        if path.is_file() and path.suffix in (".py", ".toml", ".c", ".h", ".json") \
                and "__pycache__" not in path.parts:
            h.update(str(path.relative_to(FMUS_DIR)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:16]


def cache_root():
    if os.environ.get("SHIMMY_CACHE_DIR"):
        return Path(os.environ["SHIMMY_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "shimmy-cosim"


def ensure_fmus(cache_dir=None, log=None):
    """Model name -> path of a built FMU, building them if the cache has no
    entry for the current sources."""
    root = Path(cache_dir) if cache_dir else cache_root()
    entry = root / "fmus" / source_key()
    paths = {m: entry / f"{m}.fmu" for m in SPECS}
    if all(p.exists() for p in paths.values()):
        return paths
    entry.parent.mkdir(parents=True, exist_ok=True)
    if log:
        log(f"building FMUs into {entry} (first use of these sources)")
    tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=entry.parent))
    try:
        build_all(tmp)
        try:
            os.replace(tmp, entry)
        except OSError:  # another process won the race: use its entry
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return paths
