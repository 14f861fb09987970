"""A second validator: fmu-manipulation-toolbox's ``fmutool -input X.fmu
-check`` (FMI 2.0 XSD schema plus the semantic rules the schema cannot
express) agrees with ``fmpy validate`` on every built FMU."""

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy.validation
import pytest


def _fmutool():
    exe = Path(sys.executable).parent / "fmutool"
    if exe.is_file():
        return [str(exe)]
    found = shutil.which("fmutool")
    if found is None:
        pytest.skip("fmu-manipulation-toolbox is not installed (pip install -e '.[test]')")
    return [found]


def _check(path):
    """fmutool's verdict on ``path``: (error lines, whole output)."""
    r = subprocess.run([*_fmutool(), "-input", str(path), "-check"], capture_output=True,
                       text=True, timeout=120)
    out = r.stdout + r.stderr
    # It logs "LEVEL    | message"; a problem it finds is an ERROR line (its
    # exit status stays 0 whatever it finds).
    errors = [ln for ln in out.splitlines() if ln.split("|", 1)[0].strip() in ("ERROR",
                                                                               "CRITICAL")]
    return errors, out


def test_every_fmu_passes_fmutool_check(fmu_paths):
    if not fmu_paths:
        pytest.fail("no FMU was built")
    for model, path in fmu_paths.items():
        errors, out = _check(path)
        assert errors == [], f"{model}: fmutool -check:\n{out}"
        assert "compliant with FMI-2.0" in out, f"{model}: fmutool -check:\n{out}"
        assert "No semantic error" in out, f"{model}: fmutool -check:\n{out}"
        assert fmpy.validation.validate_fmu(str(path)) == [], model


def test_fmutool_check_does_find_a_broken_model_description(fmu_paths, tmp_path):
    """The negative control of the test above: a built FMU whose first
    variable is declared twice (FMI 2.0 allows a shared valueReference, not
    a shared name) must be reported."""
    path = next(iter(fmu_paths.values()))
    with zipfile.ZipFile(path) as z:
        md = z.read("modelDescription.xml").decode()
    start = md.index("<ScalarVariable ")
    end = md.index("</ScalarVariable>", start) + len("</ScalarVariable>")
    broken = md[:end] + md[start:end] + md[end:]  # same name twice
    bad = tmp_path / path.name
    with zipfile.ZipFile(path) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.namelist():
            data = broken.encode() if item == "modelDescription.xml" else zin.read(item)
            zout.writestr(item, data)
    errors, out = _check(bad)
    assert any("several variables" in e for e in errors), out
