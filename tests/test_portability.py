"""Portability (a): a built FMU runs in a fresh Python environment that has
numpy, scipy and fmpy but not this project, with the same results."""

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from fmu_helpers import Session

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
    if model not in fmu_paths:
        pytest.skip(f"{model} FMU not built")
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
