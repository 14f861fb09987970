"""Every row of tests/bad_inputs.py, run as a real process
(``python -m orchestrator.cli``): the exit code, exactly one line on stderr
(no traceback, no usage block, no dask log) matching the row's pattern, and
no FMU built into the cache (each row must fail before any long work).

The truth is the table itself: each pattern states the option, the value
and the allowed range the message has to name."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from bad_inputs import BAD_INPUTS

from orchestrator import cli
from orchestrator.commands import ShortArgumentParser


def test_cli_uses_the_one_line_parser():
    """Every argparse error is one line: the parser (and so every
    subcommand's parser) is a ShortArgumentParser."""
    parser, _ = cli.build_parser()
    assert isinstance(parser, ShortArgumentParser)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: Seconds a row may take at most: every row is refused before any
#: simulation (a generous bound for a loaded 2-core machine, not a timing test).
ROW_TIMEOUT_S = 120


@pytest.fixture(scope="module")
def placeholders(tmp_path_factory, fmu_dir):
    """The files the rows name: an existing regular file, a vehicle file
    that is not UTF-8, one with near-zero inertias, a folder of FMUs one of
    which is truncated, an SSP whose experiment ends at 1e308 s and one
    whose SystemStructure.ssd is cut short."""
    base = tmp_path_factory.mktemp("bad_inputs")
    regular = base / "a_file"
    regular.write_text("not a folder\n")
    bad_utf8 = base / "bad_utf8.toml"
    bad_utf8.write_bytes(b'[vehicle]\nname = "\xff\xfe"\n')
    shipped = (Path(ROOT) / "fmus" / "suspension" / "default_vehicle.toml").read_text()
    tiny, n = re.subn(r"^inertia_kgm2 = \[[^\]]*\]", "inertia_kgm2 = [1e-12, 1e-12, 1e-12]",
                      shipped, flags=re.M)
    assert n > 0
    (base / "tiny_inertia.toml").write_text(tiny)
    trunc = base / "truncated_fmus"
    trunc.mkdir()
    for fmu in fmu_dir.glob("*.fmu"):
        data = fmu.read_bytes()
        # the central directory is at the end: half an archive is no zip
        (trunc / fmu.name).write_bytes(data[: len(data) // 2] if fmu.name == "Tire.fmu"
                                       else data)
    ssp = base / "shipped.ssp"
    res = _shimmy(["export-ssp", "--fmu-dir", str(fmu_dir), str(ssp)], base, {})
    assert res.returncode == 0, res.stderr
    huge = _rewrite_ssd(ssp, base / "huge.ssp",
                        lambda d: re.sub(rb'stopTime="[^"]*"', b'stopTime="1e308"', d))
    assert b'stopTime="1e308"' in zipfile.ZipFile(huge).read("SystemStructure.ssd")
    broken = _rewrite_ssd(ssp, base / "broken.ssp", lambda d: d[:500])
    return {"file": str(regular), "bad_utf8": str(bad_utf8), "truncated_fmu_dir": str(trunc),
            "huge_ssp": str(huge), "broken_ssp": str(broken), "fmu_dir": str(fmu_dir),
            "tiny_inertia": str(base / "tiny_inertia.toml")}


def _rewrite_ssd(src, dst, edit):
    """A copy of the archive ``src`` with its SystemStructure.ssd edited."""
    with zipfile.ZipFile(src) as zi, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zo:
        for item in zi.infolist():
            data = zi.read(item)
            zo.writestr(item, edit(data) if item.filename == "SystemStructure.ssd" else data)
    return dst


def _shimmy(argv, cwd, env_extra):
    env = dict(os.environ, PYTHONWARNINGS="ignore", MPLBACKEND="Agg", **env_extra)
    env["PYTHONPATH"] = ROOT + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *argv], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=ROW_TIMEOUT_S)


def test_table_ids_unique():
    ids = [row[0] for row in BAD_INPUTS]
    assert len(ids) == len(set(ids))


@pytest.mark.parametrize("row_id, argv, code, pattern", BAD_INPUTS,
                         ids=[row[0] for row in BAD_INPUTS])
def test_bad_input(row_id, argv, code, pattern, placeholders, tmp_path):
    cache = tmp_path / "cache"
    cache.mkdir()
    values = dict(placeholders, out=str(tmp_path / "out"))
    argv = [a.format(**values) for a in argv]
    res = _shimmy(argv, tmp_path, {"SHIMMY_CACHE_DIR": str(cache)})
    lines = res.stderr.strip().splitlines()
    assert "Traceback" not in res.stderr, res.stderr
    assert len(lines) == 1, res.stderr
    assert res.returncode == code, (res.returncode, res.stderr)
    assert re.search(pattern, lines[0]), (pattern, lines[0])
    assert not any(cache.iterdir()), "the row built FMUs before failing"
    assert not (tmp_path / "out").exists() or code != 2, "refused, yet wrote --out"


def test_short_parser_one_line(capsys):
    """ShortArgumentParser in-process (independent of cli.py's wiring): an
    unknown option of a subcommand names the subcommand."""
    top = ShortArgumentParser(prog="shimmy")
    sub = top.add_subparsers(dest="command")
    sub.add_parser("run").add_argument("--step", type=float)
    with pytest.raises(SystemExit) as exc:
        top.parse_args(["run", "--bogus"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err == "shimmy run: error: unrecognized arguments: --bogus; see shimmy run --help\n"
    with pytest.raises(SystemExit):
        top.parse_args(["run", "--step", "x"])
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("shimmy run: error: argument --step")
    ns = top.parse_args(["run", "--step", "0.5"])
    assert ns.step == 0.5
