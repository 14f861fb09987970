"""``shimmy report`` and the HTML helper: one
self-contained HTML file (PNGs as data URIs, inline CSS, nothing external)
with every section; a section that cannot run becomes a "not available"
note; exit 1 only when a required section failed."""

import base64
import importlib.util
import json
import os
import re
import subprocess
import sys

import pytest

from orchestrator.report.html import (
    Image,
    Note,
    Section,
    Table,
    html_document,
    png_data_uri,
    unavailable,
    write_html,
)

TITLES = ("Vehicle", "K&amp;C (SPMD rig)", "Modes", "Transfer paths", "Stability map",
          "Run-up", "Taguchi L27")
STUDIES = {"runup": "orchestrator.studies.runup", "taguchi": "orchestrator.studies.taguchi_study"}


def _shimmy(*args, cwd=None, timeout=300):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def _assert_self_contained(text):
    assert text.startswith("<!DOCTYPE html>")
    assert 'src="http' not in text and "src='http" not in text
    assert not re.search(r'(?:src|href)="(?!data:|#)', text), "external reference"
    assert "<script" not in text and "<link" not in text and "@import" not in text
    assert "<style>" in text


def _present(module):
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def test_report_quick_serial(tmp_path):
    out = tmp_path / "rep"
    res = _shimmy("report", "--quick", "--serial", "--no-progress", "--json", "--out", str(out))
    assert res.returncode == 0, res.stderr[-3000:]
    summary = json.loads(res.stdout)
    files = os.listdir(out)
    assert files == ["report.html"]  # one file, no PNGs or temporary files left
    assert summary["report"] == str(out / "report.html")
    text = (out / "report.html").read_text(encoding="utf-8")
    _assert_self_contained(text)
    for title in TITLES:
        assert f">{title}" in text, title

    # Embedded PNGs: real images.
    uris = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', text)
    assert len(uris) >= 10
    assert all(base64.b64decode(u[:24])[:8] == b"\x89PNG\r\n\x1a\n" for u in uris)

    status = {r["key"]: r for r in summary["sections"]}
    for key in ("vehicle", "kc", "modes", "transfer", "stability"):
        assert status[key]["status"] == "ok", status[key]
    for key, module in STUDIES.items():
        if _present(module):
            assert status[key]["status"] == "ok", status[key]
        else:  # the study is not written yet: a note, not a failure
            assert status[key]["status"] == "unavailable"
            assert f"not available: module {module} is not installed" in text
    # Content checks, section by section.
    assert "parallel_travel" not in text or "parallel travel" in text
    assert "linear wheel rate" in text                     # K&C
    assert "wheel longitudinal" in text                    # modes
    assert "Peaks of the transfer paths" in text           # transfer
    assert "Self-excited" in text or "stable at every speed" in text  # stability
    assert 'class="flag"' in text                          # unstable rows flagged
    assert "QUICK" in text                                 # says it is coarse


def test_report_skip_and_required_failure(tmp_path, monkeypatch, capsys):
    """In process: a skipped section is a note; a failing required section
    is a red note in a report that is still written, and exit status 1; a
    failing optional section does not change the exit status."""
    from orchestrator.cli import main
    from orchestrator.report import sections as report_sections

    def boom(*a, **k):
        raise RuntimeError("solver exploded at 17 Hz")

    skip = ["--skip", "kc", "--skip", "modes", "--skip", "stability", "--skip", "runup"]
    monkeypatch.setattr(report_sections, "transfer_section", boom)
    monkeypatch.setattr(report_sections, "taguchi_section", boom)
    status = main(["report", "--quick", "--serial", "--out", str(tmp_path), *skip])
    assert status == 1
    text = (tmp_path / "report.html").read_text(encoding="utf-8")
    _assert_self_contained(text)
    assert "not available: the analysis failed: RuntimeError: solver exploded at 17 Hz" in text
    assert "not available: left out with --skip" in text
    err = capsys.readouterr().err
    assert "required section(s) failed: Transfer paths" in err

    # Only the optional Taguchi fails: status 0 (1 with --strict).
    monkeypatch.setattr(report_sections, "transfer_section",
                        lambda *a, **k: unavailable("x", "fine"))
    skip += ["--skip", "transfer"]
    assert main(["report", "--quick", "--serial", "--out", str(tmp_path), *skip]) == 0
    assert main(["report", "--quick", "--serial", "--strict", "--out", str(tmp_path),
                 *skip]) == 1
    assert sorted(os.listdir(tmp_path)) == ["report.html"]


def test_report_bad_scheduler_is_a_user_error(tmp_path):
    res = _shimmy("report", "--scheduler", "nonsense", "--out", str(tmp_path))
    assert res.returncode == 2
    assert "--scheduler 'nonsense'" in res.stderr and "Traceback" not in res.stderr


def test_html_document_blocks(tmp_path):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(2, 1.5))
    fig.subplots().plot([0, 1], [1, 0])
    png = tmp_path / "a.png"
    fig.savefig(png)
    doc = html_document(
        "Run-up <study>",
        [Section("A & B", ["x < y", Table(["v [km/h]", "f [Hz]", "ok"],
                                         [[110.25, 15.123456, True], [float("nan"), 29770.0,
                                                                      False]],
                                         caption="peaks", formats=[".1f", None, None],
                                         flags=[False, True]),
                           Image(png, "from a file"), Image(fig, "from a Figure"),
                           Image(png.read_bytes(), "from bytes"), Note("careful", "warning")]),
         {"title": "Second", "blocks": ["plain dict section"]},
         unavailable("Third", "module x is not installed")],
        meta={"vehicle": "E90"})
    _assert_self_contained(doc)
    assert "<title>Run-up &lt;study&gt;</title>" in doc
    assert "<p>x &lt; y</p>" in doc
    assert doc.count("data:image/png;base64,") == 3
    assert ">110.2<" in doc or ">110.3<" in doc
    assert ">15.12<" in doc and ">29770<" in doc and ">yes<" in doc and ">\u2013<" in doc
    assert '<tr class="flag">' in doc
    assert 'href="#a-b"' in doc and 'id="third"' in doc
    assert "not available: module x is not installed" in doc
    with pytest.raises(ValueError, match="not a PNG"):
        png_data_uri(b"GIF89a...")

    path = write_html(tmp_path / "sub" / "r.html", doc)
    assert open(path, encoding="utf-8").read() == doc
    assert os.listdir(tmp_path / "sub") == ["r.html"]  # no temporary file left


def test_modes_section_refuses_impossible_modes(tmp_path):
    """The report's modes section applies the passive-system check of
    `shimmy modes`: a data set with inertias of 1e-12 kg m^2 (allowed by
    the schema, numerically singular) gives a ModesError naming the mode,
    not a table with negative damping ratios."""
    import re
    from pathlib import Path

    from fmus.suspension.vehicle import load_vehicle
    from orchestrator.analysis.modes import ModesError
    from orchestrator.report.sections import modes_section

    root = Path(__file__).resolve().parents[1]
    shipped = (root / "fmus" / "suspension" / "default_vehicle.toml").read_text()
    tiny, n = re.subn(r"^inertia_kgm2 = \[[^\]]*\]", "inertia_kgm2 = [1e-12, 1e-12, 1e-12]",
                      shipped, flags=re.M)
    assert n > 0
    path = tmp_path / "tiny.toml"
    path.write_text(tiny)
    with pytest.raises(ModesError, match=r"mode \d+ .*damping|non-finite"):
        modes_section(load_vehicle(str(path)), tmp_path / "png", quick=True)
