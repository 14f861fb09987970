"""Portability: (a) a built FMU runs in a fresh Python environment that has
numpy, scipy and fmpy but not this project, with the same results; (b) the
FMUs need nothing but numpy and scipy on Python 3.10 and 3.13 (statically:
what the shipped modules import; at run time: what an FMU actually loads)."""

import ast
import json
import os
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmu_helpers import Session

from fmus.framework.build import shipped_package

SCRIPT = textwrap.dedent("""
    import json, sys
    import fmpy
    from fmpy.fmi2 import FMU2Slave
    path, n, h = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    inputs = json.loads(sys.argv[4])
    md = fmpy.read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outs = [v.name for v in md.modelVariables if v.causality == "output"]
    d = fmpy.extract(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="p")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.setReal([vr[k] for k in inputs], list(inputs.values()))
    for k in range(n):
        fmu.doStep(k * h, h)
    y = fmu.getReal([vr[o] for o in outs])
    fmu.terminate(); fmu.freeInstance()
    leaked = sorted(m for m in sys.modules if m.split(".")[0] in ("fmus", "orchestrator"))
    print(json.dumps({"outputs": dict(zip(outs, y)), "project_modules": leaked}))
""")


@pytest.fixture(scope="module")
def bare_python(tmp_path_factory):
    """A venv with only numpy, scipy and fmpy (pip's cache makes it quick
    after the project's own install)."""
    env_dir = tmp_path_factory.mktemp("bare") / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(env_dir)], check=True)
    py = env_dir / "bin" / "python"
    import fmpy
    import numpy
    import scipy
    pins = [f"numpy=={numpy.__version__}", f"scipy=={scipy.__version__}",
            f"fmpy=={fmpy.__version__}"]
    r = subprocess.run([str(py), "-m", "pip", "install", "--quiet", *pins],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.fail(f"could not create the bare environment: {r.stderr[-2000:]}")
    return py


@pytest.mark.parametrize("model,inputs", [
    ("Suspension", {"Fx_left": 1000.0, "Fz_right": -500.0}),
    ("Steering", None), ("Tire", None), ("Road", None),
])
def test_fmu_runs_without_the_project(bare_python, fmu_paths, model, inputs, tmp_path):
    path = fmu_paths[model]
    probe = Session(path)
    if inputs is None:
        names = [v.name for v in probe.md.modelVariables
                 if v.causality == "input" and v.type == "Real"]
        inputs = {n: 0.01 * (k + 1) for k, n in enumerate(names)}
    probe.close()
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": str(tmp_path)}
    r = subprocess.run([str(bare_python), "-c", SCRIPT, str(path), "40", "0.001",
                        json.dumps(inputs)], capture_output=True, text=True, env=env,
                       cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert got["project_modules"] == []
    s = Session(path).init()
    try:
        s.set(inputs)
        for k in range(40):
            s.fmu.doStep(k * 1e-3, 1e-3)
        names = list(got["outputs"])
        ref = s.get(names)
    finally:
        s.close()
    # Same code, same numpy/scipy versions: identical up to round-off.
    np.testing.assert_allclose([got["outputs"][n] for n in names], ref, rtol=1e-12, atol=1e-15)


# --- Portability (b): the FMUs need only numpy and scipy on Python 3.10-3.13 ---

TARGET_PYTHONS = ("3.10", "3.13")
PYENV = Path("/root/.pyenv/versions")
#: Top-level modules an FMU may import besides the target's standard library
#: and its own shipped package.
ALLOWED = {"numpy", "scipy", "pythonfmu", "__future__"}


def _interpreter(version):
    found = sorted(PYENV.glob(f"{version}.*/bin/python{version}")) if PYENV.is_dir() else []
    path = found[-1] if found else shutil.which(f"python{version}")
    return str(path) if path else None


def _shipped_imports(fmu_path):
    """(file, top-level module, deferred, line) of every absolute import in the
    Python files the FMU ships; deferred: inside a function body (runs only
    when that function is called, not when the module is imported)."""
    out = []
    with zipfile.ZipFile(fmu_path) as z:
        for name in z.namelist():
            if not (name.startswith("resources/") and name.endswith(".py")):
                continue
            tree = ast.parse(z.read(name), name)

            def walk(node, deferred):
                for child in ast.iter_child_nodes(node):
                    d = deferred or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef,
                                                       ast.Lambda))
                    if isinstance(child, ast.Import):
                        out.extend((name, a.name.split(".")[0], d, child.lineno)
                                   for a in child.names)
                    elif isinstance(child, ast.ImportFrom) and child.level == 0:
                        out.append((name, child.module.split(".")[0], d, child.lineno))
                    walk(child, d)

            walk(tree, False)
    return out


def _not_allowed(fmu_path, stdlib):
    own = shipped_package(fmu_path)
    return [(f, m, d, ln) for f, m, d, ln in _shipped_imports(fmu_path)
            if m not in stdlib and m not in ALLOWED and m != own]


@pytest.fixture(scope="session")
def target_pythons(tmp_path_factory):
    """Python version -> (venv python with only numpy, scipy and fmpy, its
    ``sys.stdlib_module_names``), or None when that interpreter is absent."""
    envs = {}
    root = tmp_path_factory.mktemp("target_pythons")
    for version in TARGET_PYTHONS:
        base = _interpreter(version)
        if base is None:
            envs[version] = None
            continue
        env_dir = root / f"py{version}"
        subprocess.run([base, "-m", "venv", str(env_dir)], check=True, timeout=120)
        py = env_dir / "bin" / "python"
        r = subprocess.run([str(py), "-m", "pip", "install", "--quiet", "numpy", "scipy", "fmpy"],
                           capture_output=True, text=True, timeout=600)
        if r.returncode != 0:
            pytest.fail(f"could not create the Python {version} environment: {r.stderr[-2000:]}")
        names = subprocess.run([str(py), "-c", "import json, sys; "
                                "print(json.dumps(sorted(sys.stdlib_module_names)))"],
                               capture_output=True, text=True, check=True).stdout
        envs[version] = (py, set(json.loads(names)))
    return envs


def _target(target_pythons, version):
    if target_pythons[version] is None:
        pytest.skip(f"no Python {version} interpreter on this machine (looked in {PYENV} "
                    f"and on PATH)")
    return target_pythons[version]


@pytest.mark.parametrize("version", TARGET_PYTHONS)
def test_shipped_modules_import_only_stdlib_numpy_scipy(fmu_paths, target_pythons, version):
    """Static: at import time, no module shipped in any FMU imports anything
    but the target Python's standard library, numpy, scipy, pythonfmu and
    the FMU's own package. Imports inside functions are allowed to reach
    further only if the FMU never runs them: the run-time test below checks
    that on the target Python, where those packages are not even installed."""
    _, stdlib = _target(target_pythons, version)
    if not fmu_paths:
        pytest.fail("no FMU was built")
    bad = {m: [x for x in _not_allowed(p, stdlib) if not x[2]] for m, p in fmu_paths.items()}
    assert all(not v for v in bad.values()), bad
    # The allowed set is not trivially everything: tomllib is stdlib on 3.11+
    # only, and would be caught on 3.10.
    assert ("tomllib" in stdlib) == (version != "3.10")


RUN_SCRIPT = textwrap.dedent("""
    import importlib.util, json, os, sys, sysconfig
    import fmpy
    from fmpy.fmi2 import FMU2Slave
    path, n, h = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    deferred = json.loads(sys.argv[4])
    md = fmpy.read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    ins = [v.name for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
    outs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    d = fmpy.extract(path)
    before = set(sys.modules)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="p")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.setReal([vr[k] for k in ins], [0.01 * (i + 1) for i in range(len(ins))])
    for k in range(n):
        fmu.doStep(k * h, h)
    y = fmu.getReal([vr[o] for o in outs])
    fmu.terminate(); fmu.freeInstance()
    import numpy, scipy
    roots = [os.path.realpath(p) for p in (
        sysconfig.get_path("stdlib"), sysconfig.get_path("platstdlib"), d,
        os.path.dirname(numpy.__file__), os.path.dirname(scipy.__file__))]
    foreign = []
    for name in sorted(set(sys.modules) - before):
        f = getattr(sys.modules[name], "__file__", None)
        if f and not any(os.path.realpath(f).startswith(r + os.sep) for r in roots):
            foreign.append([name, f])
    print(json.dumps({
        "outputs": dict(zip(outs, y)), "foreign": foreign,
        "deferred_loaded": [m for m in deferred if m in sys.modules],
        "deferred_installed": [m for m in deferred if importlib.util.find_spec(m)],
        "python": list(sys.version_info[:2])}))
""")


@pytest.mark.parametrize("version", TARGET_PYTHONS)
def test_every_fmu_runs_on_python(fmu_paths, target_pythons, version, tmp_path):
    """Run time: each FMU instantiates and steps in a venv of the target
    Python with only numpy, scipy and fmpy; everything the FMU imports
    while doing so comes from that Python's standard library, numpy, scipy
    or the FMU itself; the function-level imports the static check let
    through are neither installed there nor loaded. Results equal this
    interpreter's in-process run."""
    py, stdlib = _target(target_pythons, version)
    env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": str(tmp_path)}
    for model, path in fmu_paths.items():
        deferred = sorted({m for _, m, d, _ in _not_allowed(path, stdlib) if d})
        r = subprocess.run([str(py), "-c", RUN_SCRIPT, str(path), "20", "0.001",
                            json.dumps(deferred)], capture_output=True, text=True, env=env,
                           cwd=tmp_path, timeout=300)
        assert r.returncode == 0, f"{model} on Python {version}:\n{r.stderr[-3000:]}"
        got = json.loads(r.stdout.strip().splitlines()[-1])
        assert got["python"] == [int(x) for x in version.split(".")]
        assert got["foreign"] == [], (model, got["foreign"])
        assert got["deferred_installed"] == [] and got["deferred_loaded"] == [], (model, got)
        s = Session(path).init()
        try:
            names = [v.name for v in s.md.modelVariables
                     if v.causality == "input" and v.type == "Real"]
            s.set({n: 0.01 * (k + 1) for k, n in enumerate(names)})
            for k in range(20):
                s.fmu.doStep(k * 1e-3, 1e-3)
            outs = list(got["outputs"])
            ref = np.array(s.get(outs))
        finally:
            s.close()
        # Another numpy/scipy build (BLAS, expm) changes only round-off,
        # ~1e-16 relative per operation; 20 steps of these stable models
        # amplify it by far less than 1e6, hence rtol 1e-10 with an
        # absolute floor at 1e-10 of the largest output for outputs at 0.
        scale = max(1.0, float(np.max(np.abs(ref)))) if ref.size else 1.0
        np.testing.assert_allclose([got["outputs"][n] for n in outs], ref, rtol=1e-10,
                                   atol=1e-10 * scale, err_msg=f"{model} on {version}")
