"""``shimmy runup``, ``shimmy taguchi`` and ``shimmy report`` publish their
files as one result set (orchestrator.cosim.resultset): a second study into
a folder whose lock is held is refused before any work, and a study with a
failed case or stage goes beside the previous complete set, never over it.

The failures are provoked in a child process that replaces one task or
stage function with one that raises, then runs the command line: the real
command path, without a physically failing model."""

import json
import os
import subprocess
import sys

import pytest

from orchestrator.cosim.resultset import ResultSet

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ENV = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=ROOT)

#: A short run-up (about 3 s of simulated time per mass; see test_runup.py).
RUNUP = ("--serial", "--v-start", "95", "--v-end", "135", "--acceleration", "4",
         "--settle", "0.5", "--no-plots")
#: A transfer-response Taguchi study without the time-domain stages.
TAGUCHI = ("--response", "transfer", "--serial", "--no-progress", "--agreement", "none",
           "--confirm-time", "2", "--no-plots")

#: Child: patch ``module.name`` with a function that raises (for a run-up
#: case: only for the 40 g mass), then run the command line.
CHILD = """
import sys
import importlib

module, name, argv = sys.argv[1], sys.argv[2], sys.argv[3:]
mod = importlib.import_module(module)
orig = getattr(mod, name)

def failing(*args, **kw):
    if name == "runup_case" and args[0]["unbalance_g"] != 40.0:
        return orig(*args, **kw)
    raise RuntimeError("provoked failure\\nsecond line")

setattr(mod, name, failing)
from orchestrator.cli import main
sys.exit(main(argv))
"""


def _shimmy(*args):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args],
                          capture_output=True, text=True, timeout=300, env=ENV)


def _patched(module, name, *args):
    return subprocess.run([sys.executable, "-c", CHILD, module, name, *args],
                          capture_output=True, text=True, timeout=300, env=ENV)


def _old_set(out, marker):
    """A previous complete set: a folder holding the marker file."""
    out.mkdir()
    (out / marker).write_text('{"old": true}\n')


def _incomplete(out):
    (inc,) = out.parent.glob(out.name + ".incomplete-*")
    return inc


@pytest.mark.parametrize("command, marker, extra", [
    ("runup", "summary.json", RUNUP), ("taguchi", "taguchi.json", TAGUCHI),
    ("report", "report.html", ("--quick", "--serial", "--no-progress"))])
def test_second_study_refused_while_the_lock_is_held(command, marker, extra, fmu_dir,
                                                     tmp_path):
    out = tmp_path / "out"
    _old_set(out, marker)
    with ResultSet(out, marker=marker):
        fmus = () if command == "report" else ("--fmu-dir", str(fmu_dir))
        p = _shimmy(command, *extra, *fmus, "--out", str(out))
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "another run is writing into this folder" in lines[0], p.stderr
    assert (out / marker).read_text() == '{"old": true}\n'
    assert not list(tmp_path.glob("out.incomplete-*"))


def test_runup_with_a_failed_case_goes_beside_the_complete_set(fmu_dir, tmp_path):
    out = tmp_path / "out"
    _old_set(out, "summary.json")
    p = _patched("orchestrator.studies.runup", "runup_case", "runup", *RUNUP, "--json",
                 "--masses", "0,40", "--fmu-dir", str(fmu_dir), "--out", str(out))
    assert p.returncode == 1, p.stderr
    assert (out / "summary.json").read_text() == '{"old": true}\n'
    inc = _incomplete(out)
    s = json.loads((inc / "summary.json").read_text())
    assert json.loads(p.stdout) == s
    ok, bad = s["cases"]
    assert ok["complete"] and ok["peak_amplitude"] > 0
    assert not bad["complete"] and bad["failure"] == "RuntimeError: provoked failure second line"
    assert set(s["files"]) == {"tracking_json", "report_html", "summary"}
    for path in s["files"].values():
        assert os.path.dirname(path) == str(inc) and os.path.getsize(path) > 0
    last = p.stderr.strip().splitlines()[-1]
    assert "run-up incomplete" in last and "40 g failed" in last and str(inc) in last


def test_taguchi_with_a_failed_stage_keeps_the_runs_beside_the_complete_set(fmu_dir,
                                                                            tmp_path):
    """The confirmation stage fails: the 27 runs, the ANOVA, the optimum and
    the K&C stage (before it) are written, marked incomplete with the stage
    and its one-line cause; exit 1."""
    out = tmp_path / "out"
    _old_set(out, "taguchi.json")
    p = _patched("orchestrator.studies.taguchi_study", "confirmation", "taguchi", *TAGUCHI,
                 "--json", "--fmu-dir", str(fmu_dir), "--out", str(out))
    assert p.returncode == 1, p.stderr
    assert (out / "taguchi.json").read_text() == '{"old": true}\n'
    inc = _incomplete(out)
    r = json.loads((inc / "taguchi.json").read_text())
    assert json.loads(p.stdout) == r
    assert r["complete"] is False
    assert r["failed_stage"] == {"stage": "confirmation",
                                 "cause": "RuntimeError: provoked failure second line"}
    assert len(r["runs"]) == 27 and r["anova"] and r["optimum_code"]
    assert r["kc"] is not None and r["confirmation"] is None
    assert r["files"] == {"json": str(inc / "taguchi.json")}
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "confirmation failed" in lines[0] and str(inc) in lines[0]


def test_taguchi_with_failed_runs_goes_beside_the_complete_set(fmu_dir, tmp_path):
    out = tmp_path / "out"
    _old_set(out, "taguchi.json")
    p = _patched("orchestrator.studies.taguchi_study", "taguchi_run", "taguchi", *TAGUCHI,
                 "--fmu-dir", str(fmu_dir), "--out", str(out))
    assert p.returncode == 1, p.stderr
    assert (out / "taguchi.json").read_text() == '{"old": true}\n'
    r = json.loads((_incomplete(out) / "taguchi.json").read_text())
    assert r["complete"] is False and r["runs"] == [] and len(r["failed"]) == 27
