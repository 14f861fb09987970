"""The FMU cache is keyed by the building environment: FMUs whose native
loader bakes in another interpreter's paths are never handed out, and
``shimmy export-ssp`` never packs them."""

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from fmus.framework.build import FMUS_DIR, SPECS, build_environment
from orchestrator.cosim.fmu_cache import current_environment, ensure_fmus, source_key

REPO = FMUS_DIR.parent
OTHER = "3.13"


def test_key_changes_with_every_baked_value():
    env = current_environment()
    for key in ("executable", "libpython_path", "libpython_soname", "pythonhome",
                "py_full_version", "stdlib_landmark", "site_dirs"):
        assert key in env, key
    assert source_key() == source_key(env)
    changed = {
        "executable": "/elsewhere/venv/bin/python",
        "libpython_path": "/elsewhere/lib/libpython3.11.so.1.0",
        "libpython_soname": "libpython3.11d.so.1.0",
        "pythonhome": "/elsewhere",
        "py_full_version": "3.11.99",
        "stdlib_landmark": "lib64/python3.11/os.py",
        "site_dirs": [*env["site_dirs"], "/elsewhere/site-packages"],
    }
    keys = {source_key(env)}
    for key, value in changed.items():
        keys.add(source_key(dict(env, **{key: value})))
    assert len(keys) == 1 + len(changed)


@pytest.fixture(scope="module")
def other_python(tmp_path_factory):
    """A Python 3.13 venv that can build the FMUs from this checkout
    (numpy, scipy, fmpy, pythonfmu; the project itself by PYTHONPATH)."""
    found = sorted(Path("/root/.pyenv/versions").glob(f"{OTHER}.*/bin/python{OTHER}"))
    base = str(found[-1]) if found else shutil.which(f"python{OTHER}")
    if not base:
        pytest.skip(f"no Python {OTHER} on this machine to build FMUs of another environment")
    env_dir = tmp_path_factory.mktemp("other_env") / "venv"
    subprocess.run([base, "-m", "venv", str(env_dir)], check=True, timeout=120)
    py = env_dir / "bin" / "python"
    import pythonfmu
    r = subprocess.run([str(py), "-m", "pip", "install", "--quiet", "numpy", "scipy", "fmpy",
                        f"pythonfmu=={pythonfmu.__version__}"],
                       capture_output=True, text=True, timeout=600)
    if r.returncode != 0:
        pytest.fail(f"could not create the Python {OTHER} environment: {r.stderr[-2000:]}")
    return py


def _foreign_entry(other_python, cache):
    """Fill ``cache`` through the other environment's own ensure_fmus; returns its entry."""
    code = ("import sys; from orchestrator.cosim.fmu_cache import ensure_fmus; "
            "print(next(iter(ensure_fmus(sys.argv[1]).values())).parent)")
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": str(cache),
           "PYTHONPATH": str(REPO)}
    r = subprocess.run([str(other_python), "-c", code, str(cache)], capture_output=True,
                       text=True, env=env, cwd=cache, timeout=600)
    if r.returncode != 0:
        pytest.fail(f"Python {OTHER} could not build the FMUs:\n{r.stderr[-3000:]}")
    return Path(r.stdout.strip().splitlines()[-1])


def test_cache_never_hands_out_fmus_of_another_environment(other_python, tmp_path):
    cache = tmp_path / "cache"
    cache.mkdir()
    foreign = _foreign_entry(other_python, cache)
    theirs = build_environment(foreign / "Tire.fmu")
    assert theirs["py_version"] == OTHER and theirs != current_environment()
    ours = ensure_fmus(cache)
    assert {p.parent for p in ours.values()} != {foreign}
    for p in ours.values():
        assert build_environment(p) == current_environment(), p
    # An entry at our key that holds foreign FMUs (a cache written before
    # the key covered the environment, or a copied folder) is rebuilt.
    mine = next(iter(ours.values())).parent
    shutil.rmtree(mine)
    shutil.copytree(foreign, mine)
    again = ensure_fmus(cache)
    assert next(iter(again.values())).parent == mine
    for p in again.values():
        assert build_environment(p) == current_environment(), p


def test_export_ssp_never_packs_fmus_of_another_environment(other_python, tmp_path):
    cache = tmp_path / "cache"
    cache.mkdir()
    foreign = _foreign_entry(other_python, cache)
    # Planted where this environment looks first: the old, environment-blind
    # cache would have packed these.
    mine = cache / "fmus" / source_key()
    shutil.copytree(foreign, mine)
    out = tmp_path / "system.ssp"
    env = dict(os.environ, SHIMMY_CACHE_DIR=str(cache))
    r = subprocess.run([sys.executable, "-m", "orchestrator.cli", "export-ssp", str(out)],
                       capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    with zipfile.ZipFile(out) as z:
        packed = [n for n in z.namelist() if n.startswith("resources/") and n.endswith(".fmu")]
        assert packed, z.namelist()
        for name in packed:
            fmu = tmp_path / Path(name).name
            fmu.write_bytes(z.read(name))
            assert build_environment(fmu) == current_environment(), name
    assert {Path(n).stem for n in packed} <= set(SPECS)
