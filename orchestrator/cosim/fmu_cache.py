"""FMUs built on first use and cached, keyed by their source and by the
environment that builds them.

The key hashes every file that goes into an FMU (``fmus/**``: Python, TOML,
C), the pythonfmu version, and the building interpreter with every path the
FMU bakes in (``sys.executable``, ``sys.version``, libpython, base prefix,
standard-library landmark, the site-packages holding numpy and scipy): an
edit, an upgrade, or another interpreter or venv sharing the cache gets its
own entry, never FMUs whose native loader points into another environment.
Each FMU also records its build environment; an entry whose FMUs do not
match the current one (a cache written before the key covered the
environment, a copied cache folder) is rebuilt, not used.

The cache lives in ``$SHIMMY_CACHE_DIR`` or ``$XDG_CACHE_HOME/shimmy-cosim``
(default ``~/.cache/shimmy-cosim``); a build goes to a temporary folder
renamed into place, so an interrupted build never leaves a half cache entry.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

from fmus.framework.build import FMUS_DIR, SPECS, BuildError, build_all, build_environment

__all__ = ["source_key", "cache_root", "ensure_fmus", "current_environment", "fmu_paths",
           "FmuDirError", "SYSTEM_MODELS"]

#: The models of the shipped system, one FMU file each (``<Model>.fmu``).
SYSTEM_MODELS = ("Suspension", "Tire", "Road", "Steering")


class FmuDirError(ValueError):
    """A folder given for pre-built FMUs is not one or lacks a model."""


def fmu_paths(fmu_dir: str | os.PathLike | None = None, log=None) -> dict[str, Path]:
    """Model name -> FMU path for the shipped system.

    Parameters
    ----------
    fmu_dir : path, optional
        Folder of pre-built ``<Model>.fmu`` files (``shimmy build-fmus
        --out DIR``); every model of :data:`SYSTEM_MODELS` must be there.
        Without it, the FMU cache (:func:`ensure_fmus`, built on first use).
    log : callable, optional
        Receives progress messages of a build.
    """
    if fmu_dir is None:
        return ensure_fmus(log=log)
    d = Path(fmu_dir)
    if not d.is_dir():
        raise FmuDirError(f"--fmu-dir {str(fmu_dir)!r} is not a directory")
    missing = [f"{m}.fmu" for m in SYSTEM_MODELS if not (d / f"{m}.fmu").is_file()]
    if missing:
        raise FmuDirError(f"--fmu-dir {str(fmu_dir)!r} has no {', '.join(missing)} "
                          f"(build them with `shimmy build-fmus --out {fmu_dir}`)")
    return {m: (d / f"{m}.fmu").resolve() for m in SYSTEM_MODELS}


def current_environment() -> dict:
    """What an FMU built by this process bakes in (see
    :func:`fmus.framework.native_build.baked_environment`)."""
    from fmus.framework.native_build import baked_environment

    return baked_environment()


def source_key(environment=None):
    """Hex digest of the FMU sources and the build environment.

    Parameters
    ----------
    environment : dict, optional
        The environment to key on (default :func:`current_environment`).

    Returns
    -------
    str
        16 hex digits.
    """
    import pythonfmu

    env = current_environment() if environment is None else environment
    h = hashlib.sha256()
    h.update(sys.version.encode())
    h.update(getattr(pythonfmu, "__version__", "?").encode())
    h.update(json.dumps(env, sort_keys=True).encode())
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


def _usable(paths, env):
    for p in paths.values():
        if not p.exists():
            return False
        try:
            if build_environment(p) != env:
                return False
        except BuildError:
            return False
    return True


def ensure_fmus(cache_dir=None, log=None):
    """Model name -> path of a built FMU, building them if the cache has no
    entry for the current sources and environment (or an entry whose FMUs
    were built in another environment)."""
    env = current_environment()
    root = Path(cache_dir) if cache_dir else cache_root()
    entry = root / "fmus" / source_key(env)
    paths = {m: entry / f"{m}.fmu" for m in SPECS}
    if _usable(paths, env):
        return paths
    entry.parent.mkdir(parents=True, exist_ok=True)
    if log:
        log(f"building FMUs into {entry} (first use of these sources in {sys.executable})")
    tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=entry.parent))
    try:
        build_all(tmp)
        if entry.exists():  # stale or foreign: set aside, then replace
            stale = Path(tempfile.mkdtemp(prefix=".stale-", dir=entry.parent))
            try:
                os.replace(entry, stale / "entry")
            except OSError:
                pass
            shutil.rmtree(stale, ignore_errors=True)
        try:
            os.replace(tmp, entry)
        except OSError:  # another process won the race: use its entry
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if not _usable(paths, env):
        raise BuildError(f"FMU cache entry {entry} does not hold FMUs built by "
                         f"{sys.executable} after a rebuild")
    return paths
