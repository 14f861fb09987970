"""Our FMUs load and run in a host process with no Python
inside, from a clean environment (no LD_PRELOAD, PYTHONHOME, PYTHONPATH).

A small C host (tests/c_host/host.c, compiled here with the system compiler)
dlopens the FMU's binaries/linux64/<id>.so, which is our native loader
(fmus/framework/native). Its results must equal fmpy's in-process run of the
same FMU (same code, same arithmetic). Negative control: the same host on
pythonfmu's own binary fails with ``undefined symbol``.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from types import SimpleNamespace

import fmpy
import numpy as np
import pytest
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

HOST_SRC = Path(__file__).resolve().parent / "c_host" / "host.c"
CLEAN_ENV = {"PATH": "/usr/bin:/bin"}
FX = 1000.0  # the value of the first Real input when its range allows it
STEP = 1e-3
N_STEPS = 40


def _fmi_headers():
    return Path(fmpy.__file__).resolve().parent / "c-code"


@pytest.fixture(scope="module")
def host_exe(tmp_path_factory):
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc, "no C compiler (cc/gcc): needed for the native loader and this host"
    exe = tmp_path_factory.mktemp("c_host") / "host"
    subprocess.run([cc, "-O2", "-Wall", "-Werror", "-pthread", "-I", str(_fmi_headers()),
                    str(HOST_SRC), "-o", str(exe), "-ldl"], check=True, capture_output=True,
                   text=True)
    return exe


def _extracted(path, unzip):
    """The FMU unzipped, with its Real inputs and outputs picked from the
    modelDescription (variable names change with the physics)."""
    fmpy.extract(str(path), str(unzip))
    md = fmpy.read_model_description(str(path))
    mid = md.coSimulation.modelIdentifier
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outputs = [v.name for v in md.modelVariables
               if v.causality == "output" and v.type == "Real"]
    inputs = [v for v in md.modelVariables if v.causality == "input" and v.type == "Real"]
    assert inputs and outputs
    first = inputs[0]
    lo = float(first.min) if first.min is not None else -math.inf
    hi = float(first.max) if first.max is not None else math.inf
    value = FX if lo <= FX <= hi else lo + 0.3 * (hi - lo)
    return SimpleNamespace(path=path, dir=unzip, md=md, id=mid, vr=vr, outputs=outputs,
                           inputs=[v.name for v in inputs], inp=first.name, value=value,
                           loader=unzip / "binaries" / "linux64" / f"{mid}.so",
                           inner=unzip / "binaries" / "linux64" / f"{mid}_pythonfmu.so")


@pytest.fixture(scope="module")
def suspension(fmu_paths, tmp_path_factory):
    # a space in the folder name: the resource URI must be decoded right
    return _extracted(fmu_paths["Suspension"], tmp_path_factory.mktemp("native") / "unzipped FMU")


@pytest.fixture(scope="module")
def steering(fmu_paths, tmp_path_factory):
    return _extracted(fmu_paths["Steering"], tmp_path_factory.mktemp("native_steering"))


def run_host(host_exe, fmu, so, cycles=2, mode="", env=None, timeout=60, inp=None, value=None,
             ders=(), guid=None, resources=None):
    """``ders``: (input name, order, value) set before every doStep; ``mode``:
    host flags separated by spaces."""
    inp = fmu.inp if inp is None else inp
    value = fmu.value if value is None else value
    args = [str(host_exe), str(so), str(resources or fmu.dir / "resources"),
            fmu.md.guid if guid is None else guid,
            str(fmu.vr[inp]), repr(value), str(N_STEPS), repr(STEP),
            ",".join(str(fmu.vr[n]) for n in fmu.outputs), str(cycles)]
    args += mode.split()
    args += [f"der={fmu.vr[n]}:{k}:{v!r}" for n, k, v in ders]
    return subprocess.run(args, env=dict(CLEAN_ENV if env is None else env),
                          capture_output=True, text=True, timeout=timeout, cwd="/")


def parse(stdout, n_out):
    """cycle -> array (N_STEPS, 1 + n_out): time and outputs."""
    lines = stdout.strip().splitlines()
    assert lines[0].startswith("cycle,step,time")
    rows = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]])
    assert rows.shape[1] == 3 + n_out
    return {int(c): rows[rows[:, 0] == c][:, 2:] for c in np.unique(rows[:, 0])}


def fmpy_run(fmu, fx=None, inp=None, ders=()):
    """The host's sequence, in this (Python) process through fmpy."""
    inp = fmu.inp if inp is None else inp
    fx = fmu.value if fx is None else fx
    s = FMU2Slave(guid=fmu.md.guid, unzipDirectory=str(fmu.dir), modelIdentifier=fmu.id,
                  instanceName="fmpy")
    s.instantiate()
    try:
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        s.setReal([fmu.vr[inp]], [fx])
        vrs = [fmu.vr[n] for n in fmu.outputs]
        rows, t = [], 0.0
        for k in range(1, N_STEPS + 1):
            if ders:
                s.setRealInputDerivatives([fmu.vr[n] for n, _, _ in ders],
                                          [o for _, o, _ in ders], [v for _, _, v in ders])
            s.doStep(currentCommunicationPoint=t, communicationStepSize=STEP)
            t = k * STEP
            rows.append([t, *s.getReal(vrs)])
        s.terminate()
    finally:
        s.freeInstance()
    return np.array(rows)


@pytest.fixture(scope="module")
def reference(suspension):
    return fmpy_run(suspension)


def test_fmu_layout_and_validation(suspension):
    assert validate_fmu(str(suspension.path)) == []
    import pythonfmu
    original = (Path(pythonfmu.__file__).parent / "resources" / "binaries" / "linux64"
                / "libpythonfmu-export.so").read_bytes()
    assert suspension.inner.read_bytes() == original
    assert suspension.loader.read_bytes() != original
    with zipfile.ZipFile(suspension.path) as z:
        names = set(z.namelist())
        assert "documentation/host_requirements.txt" in names
        assert f"binaries/linux64/{suspension.id}.so" in names


@pytest.mark.parametrize("mode", ["", "reload", "threads"],
                         ids=["same-handle", "dlclose-between", "thread-per-cycle"])
def test_c_host_clean_env_equals_fmpy(host_exe, suspension, reference, mode):
    """Two instantiate/free cycles in one process: with one library handle,
    with dlclose/dlopen between them, or each in its own short-lived thread.
    Exit code 0 also covers process exit (pythonfmu's exit-time double
    release of its PyState used to abort here; see loader.c)."""
    res = run_host(host_exe, suspension, suspension.loader, cycles=2, mode=mode)
    assert res.returncode == 0, f"host failed ({res.returncode}):\n{res.stderr[-3000:]}"
    runs = parse(res.stdout, len(suspension.outputs))
    assert sorted(runs) == [0, 1]
    # the input acts (the comparison is not of two rest states)
    assert np.max(np.abs(reference[:, 1:] - fmpy_run(suspension, fx=0.0)[:, 1:])) > 0
    for cycle, got in runs.items():
        np.testing.assert_allclose(got[:, 0], reference[:, 0], rtol=0, atol=1e-15)
        np.testing.assert_allclose(got[:, 1:], reference[:, 1:], rtol=1e-12, atol=1e-300,
                                   err_msg=f"cycle {cycle}")
    # second instantiate/free cycle in the same process: the same run again
    np.testing.assert_array_equal(runs[1], runs[0])


@pytest.mark.parametrize("mode", ["", "threads"])
def test_c_host_input_derivatives_equal_fmpy(host_exe, steering, mode):
    """A host that interpolates inputs (fmi2SetRealInputDerivatives before
    every doStep, as a master honouring canInterpolateInputs does) gets in a
    clean process what fmpy gets in-process, also when each cycle runs in
    its own thread (the loader hands the derivatives to the slave through
    thread-local state); and the derivatives act."""
    # first and second derivatives of every input: the slave reads those it uses
    ders = [(n, k, v) for n in steering.inputs for k, v in ((1, 2.0), (2, -50.0))]
    res = run_host(host_exe, steering, steering.loader, cycles=2, mode=mode, value=0.01,
                   ders=ders)
    assert res.returncode == 0, f"host failed ({res.returncode}):\n{res.stderr[-3000:]}"
    ref = fmpy_run(steering, fx=0.01, ders=ders)
    plain = fmpy_run(steering, fx=0.01)
    # the derivatives change the result well above rounding
    assert np.max(np.abs(ref[:, 1:] - plain[:, 1:])) > 1e-6 * np.max(np.abs(plain[:, 1:]))
    for cycle, got in parse(res.stdout, len(steering.outputs)).items():
        np.testing.assert_allclose(got[:, 1:], ref[:, 1:], rtol=1e-12, atol=1e-300,
                                   err_msg=f"cycle {cycle}")


def test_plain_pythonfmu_binary_fails_in_clean_env(host_exe, suspension):
    res = run_host(host_exe, suspension, suspension.inner, cycles=1)
    assert res.returncode != 0
    assert "undefined symbol" in res.stderr and "_Py" in res.stderr, res.stderr


def test_missing_libpython_is_a_clear_error(host_exe, suspension):
    bad = "/nonexistent/libpython-for-test.so"
    res = run_host(host_exe, suspension, suspension.loader, cycles=1,
                   env={**CLEAN_ENV, "SHIMMY_FMU_LIBPYTHON": bad})
    assert res.returncode == 4, res.stderr  # fmi2Instantiate returned NULL; no crash
    logged = [ln for ln in res.stderr.splitlines() if ln.startswith("[fmu host0 status=3")]
    assert logged and bad in logged[0] and "SHIMMY_FMU_LIBPYTHON" in logged[0], res.stderr


def test_fmpy_simulate_in_process(suspension):
    res = fmpy.simulate_fmu(str(suspension.path), stop_time=0.02, output_interval=STEP,
                            output=suspension.outputs[:3])
    assert len(res) >= 20
    for name in suspension.outputs[:3]:
        assert np.all(np.isfinite(res[name]))


SYSTEM_LIBPYTHON = Path("/usr/lib/x86_64-linux-gnu") / f"libpython{sys.version_info[0]}.{sys.version_info[1]}.so.1.0"


@pytest.mark.skipif(not SYSTEM_LIBPYTHON.is_file()
                    or Path(sys.base_prefix).resolve() == Path("/usr"),
                    reason="no second (distribution) libpython of the build's version here")
def test_override_with_another_libpython_of_the_same_version(host_exe, suspension, reference):
    """SHIMMY_FMU_LIBPYTHON: a distribution Python (own prefix and stdlib),
    numpy/scipy from the build's site-packages."""
    res = run_host(host_exe, suspension, suspension.loader, cycles=1,
                   env={**CLEAN_ENV, "SHIMMY_FMU_LIBPYTHON": str(SYSTEM_LIBPYTHON),
                        "SHIMMY_FMU_VERBOSE": "1"})
    assert res.returncode == 0, res.stderr[-3000:]
    assert f"SHIMMY_FMU_LIBPYTHON={SYSTEM_LIBPYTHON}" in res.stderr
    got = parse(res.stdout, len(suspension.outputs))[0]
    np.testing.assert_allclose(got[:, 1:], reference[:, 1:], rtol=1e-12, atol=1e-300)


def test_no_compiler_is_a_build_error(monkeypatch, tmp_path):
    from fmus.framework.build import BuildError
    from fmus.framework.native_build import build_loader
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.raises(BuildError, match="C compiler"):
        build_loader("Suspension", tmp_path / "Suspension.so")


def _same_as_reference(res, fmu, reference):
    assert res.returncode == 0, f"host failed ({res.returncode}):\n{res.stderr[-3000:]}"
    got = parse(res.stdout, len(fmu.outputs))[0]
    # the same code and arithmetic as the in-process run (as above)
    np.testing.assert_allclose(got[:, 1:], reference[:, 1:], rtol=1e-12, atol=1e-300)


def test_c_host_non_ascii_path_without_locale(host_exe, suspension, reference, tmp_path):
    """Installed under a non-ASCII folder and run with an empty environment
    (``env -i``: no locale, so C's ASCII): the interpreter the loader starts
    must still open the FMU's files (UTF-8 mode)."""
    target = tmp_path / "FMUs ünïcødé ✓" / "Suspension"
    shutil.copytree(suspension.dir, target)
    fmu = SimpleNamespace(**{**vars(suspension), "dir": target})
    res = run_host(host_exe, fmu, target / "binaries" / "linux64" / f"{fmu.id}.so", cycles=1,
                   env={})
    _same_as_reference(res, fmu, reference)


def test_c_host_null_resource_location(host_exe, suspension, reference):
    """NULL fmuResourceLocation (pythonfmu would abort the host): the FMU
    uses its own resources folder and warns; the run is the normal one."""
    res = run_host(host_exe, suspension, suspension.loader, cycles=1, mode="nullres")
    _same_as_reference(res, suspension, reference)
    warned = [ln for ln in res.stderr.splitlines()
              if ln.startswith("[fmu host0 status=1 logStatusWarning]")]
    assert warned and "fmuResourceLocation (NULL)" in warned[0], res.stderr


def test_c_host_wrong_guid(host_exe, suspension):
    wrong = "{12345678-0000-0000-0000-000000000000}"
    res = run_host(host_exe, suspension, suspension.loader, cycles=1, guid=wrong)
    assert res.returncode == 4, res.stderr  # fmi2Instantiate returned NULL; no crash
    logged = [ln for ln in res.stderr.splitlines()
              if ln.startswith("[fmu host0 status=3 logStatusError]")]
    assert logged and wrong in logged[0] and suspension.md.guid in logged[0], res.stderr


def test_c_host_misuse_is_error_then_runs_normally(host_exe, suspension, reference):
    """An unknown value reference and a step back in time in a C host with
    logging off: fmi2Error with a message each, and the run that follows is
    the normal one."""
    res = run_host(host_exe, suspension, suspension.loader, cycles=1, mode="misuse")
    _same_as_reference(res, suspension, reference)
    logged = [ln for ln in res.stderr.splitlines()
              if ln.startswith("[fmu host0 status=3 logStatusError]")]
    assert len(logged) == 2, res.stderr
    assert "2147483647" in logged[0] and "t = -1.0" in logged[1], res.stderr
