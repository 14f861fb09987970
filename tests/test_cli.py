"""The ``shimmy`` command line, run as a real process
(``python -m orchestrator.cli``, the console script's entry point)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from orchestrator import cli

ROOT = Path(__file__).resolve().parents[1]

MODE_KEYS = {"frequency_hz", "damping_ratio", "label", "phase"}


def shimmy(*args, cwd):
    env = dict(os.environ, PYTHONWARNINGS="ignore", MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *map(str, args)],
                          cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def assert_user_error(res, *words):
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    assert "Traceback" not in res.stderr, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def test_help(tmp_path):
    res = shimmy("--help", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    for cmd in ("vehicle", "modes"):
        assert cmd in res.stdout
    for cmd in ("modes", "vehicle", "vehicle dump", "vehicle check"):
        res = shimmy(*cmd.split(), "--help", cwd=tmp_path)
        assert res.returncode == 0, (cmd, res.stderr)
        assert "usage: shimmy" in res.stdout


def test_every_command_takes_vehicle():
    parser, _ = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    leaves = []
    for name, p in sub.choices.items():
        nested = [a for a in p._actions if a.__class__.__name__ == "_SubParsersAction"]
        leaves += [(f"{name} {n}", q) for a in nested for n, q in a.choices.items()] or [(name, p)]
    assert leaves
    for name, p in leaves:
        assert "--vehicle" in p.format_help(), f"`shimmy {name}` has no --vehicle"


def test_command_modules_exist():
    """Every module listed in cli.COMMANDS exists and registers the command
    under the listed name with the listed help line (build_parser() imports
    them all, so a missing one is an error, not a silently absent command)."""
    import importlib.util

    missing = [m for m, _ in cli.COMMANDS.values()
               if importlib.util.find_spec(f"orchestrator.commands.{m}") is None]
    assert not missing, f"command modules missing: {missing}"
    parser, _ = cli.build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    assert list(sub.choices) == list(cli.COMMANDS)
    helps = {a.dest: a.help for a in sub._choices_actions}
    assert helps == {n: h for n, (_, h) in cli.COMMANDS.items()}


def test_help_imports_no_command_module():
    """`shimmy --help` lists every command without importing their modules
    (nor numpy), which is what keeps it fast; `shimmy run --help` imports
    only the run command."""
    code = ("import sys, contextlib, io\n"
            "from orchestrator import cli\n"
            "with contextlib.redirect_stdout(io.StringIO()) as out:\n"
            "    try:\n"
            "        cli.main(sys.argv[1:])\n"
            "    except SystemExit:\n"
            "        pass\n"
            "mods = sorted(m.rsplit('.', 1)[1] for m in sys.modules\n"
            "              if m.startswith('orchestrator.commands.'))\n"
            "print(','.join(mods), 'numpy' in sys.modules)\n"
            "assert 'usage' in out.getvalue()\n")
    top = subprocess.run([sys.executable, "-c", code, "--help"], capture_output=True,
                         text=True, cwd=ROOT)
    assert top.returncode == 0, top.stderr
    assert top.stdout.strip() == "False", top.stdout  # no command module, no numpy
    run = subprocess.run([sys.executable, "-c", code, "run", "--help"], capture_output=True,
                         text=True, cwd=ROOT)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split()[0] == "run", run.stdout


def test_help_description_names_every_command():
    parser, _ = cli.build_parser()
    text = " ".join(parser.description.split())
    for name in cli.COMMANDS:
        assert name in text, name


def test_modes_json(tmp_path):
    res = shimmy("modes", "--json", "--count", "1", "--out", tmp_path / "png", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)
    modes = data["modes"]
    assert len(modes) >= 6
    for m in modes:
        assert MODE_KEYS <= set(m)
        assert m["frequency_hz"] >= 0 and 0 <= m["damping_ratio"] <= 1
        assert isinstance(m["label"], str) and m["phase"] in (
            "in_phase", "out_of_phase", "left", "right", "none")
    labels = {m["label"] for m in modes}
    assert {"wheel_hop", "wheel_longitudinal", "wheel_camber"} <= labels
    png = tmp_path / "png" / "mode_01.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list((tmp_path / "png").glob(".tmp-*"))


def test_modes_table_and_default_plots(tmp_path):
    res = shimmy("modes", "--count", "2", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "wheel_hop" in res.stdout and "freq [Hz]" in res.stdout
    assert sorted(p.name for p in (tmp_path / "out" / "modes").iterdir()) == [
        "mode_01.png", "mode_02.png"]


def test_dump_then_modes(tmp_path):
    res = shimmy("vehicle", "dump", "mine.toml", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "mine.toml").is_file()
    # refuses to overwrite without --force
    res = shimmy("vehicle", "dump", "mine.toml", cwd=tmp_path)
    assert_user_error(res, "mine.toml", "--force")
    assert shimmy("vehicle", "dump", "mine.toml", "--force", cwd=tmp_path).returncode == 0
    res = shimmy("vehicle", "check", "mine.toml", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "48 coordinates" in res.stdout and "23 independent" in res.stdout
    res = shimmy("modes", "--vehicle", "mine.toml", "--json", "--count", "0", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    dumped = json.loads(res.stdout)["modes"]
    default = json.loads(shimmy("modes", "--json", "--count", "0", cwd=tmp_path).stdout)["modes"]
    assert [m["frequency_hz"] for m in dumped] == pytest.approx(
        [m["frequency_hz"] for m in default], rel=1e-12)


def test_modes_rolling(tmp_path):
    res = shimmy("modes", "--condition", "rolling", "--json", "--count", "0", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["condition"] == "rolling"


def test_garbled_vehicle_file(tmp_path):
    (tmp_path / "bad.toml").write_text("[hardpoints\nwheel_centre_m = [0.0, 0.75\n")
    for cmd in (("modes",), ("vehicle", "check")):
        res = shimmy(*cmd, "--vehicle", "bad.toml", cwd=tmp_path)
        assert_user_error(res, "bad.toml", "not valid TOML")


def test_negative_mass(tmp_path):
    assert shimmy("vehicle", "dump", "neg.toml", cwd=tmp_path).returncode == 0
    path = tmp_path / "neg.toml"
    text = path.read_text()
    start = text.index("[parts.lower_arm]")
    i = text.index("mass_kg = 2.72", start)
    path.write_text(text[:i] + "mass_kg = -2.72" + text[i + len("mass_kg = 2.72"):])
    for cmd in (("modes", "--vehicle", "neg.toml"), ("vehicle", "check", "neg.toml")):
        res = shimmy(*cmd, cwd=tmp_path)
        assert_user_error(res, "neg.toml", "parts.lower_arm.mass_kg", "-2.72",
                          "allowed (0, 10000] kg")


def test_missing_vehicle_file(tmp_path):
    res = shimmy("modes", "--vehicle", "nowhere.toml", cwd=tmp_path)
    assert_user_error(res, "nowhere.toml", "not found")


@pytest.mark.parametrize("args", [("modes", "--count", "-1"),
                                  ("modes", "--condition", "flying"),
                                  ("nonsense",)])
def test_bad_option_value(tmp_path, args):
    res = shimmy(*args, cwd=tmp_path)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert "error:" in res.stderr


def test_no_command(tmp_path):
    res = shimmy(cwd=tmp_path)
    assert res.returncode == 2 and "usage: shimmy" in res.stderr


def test_main_in_process(tmp_path, capsys):
    """main(argv) returns the status instead of exiting."""
    assert cli.main(["modes", "--json", "--count", "0"]) == 0
    assert len(json.loads(capsys.readouterr().out)["modes"]) >= 6
    assert cli.main(["modes", "--vehicle", str(tmp_path / "x.toml"), "--count", "0"]) == 2
    assert "not found" in capsys.readouterr().err


def test_check_passive_names_the_mode():
    """A damping ratio below the round-off tolerance, or a non-finite
    frequency, is refused naming the mode; zero damping (undamped) passes."""
    from types import SimpleNamespace

    from orchestrator.analysis.modes import DAMPING_TOLERANCE, ModesError, check_passive

    def mode(f, z):
        return SimpleNamespace(frequency_hz=f, damping_ratio=z, label="steer", phase="left")

    check_passive([mode(5.0, 0.1), mode(13.0, 0.0), mode(20.0, -0.5 * DAMPING_TOLERANCE)])
    with pytest.raises(ModesError, match=r"mode 2 \(steer left, 13 Hz\) has damping ratio -0.04"):
        check_passive([mode(5.0, 0.1), mode(13.0, -0.041)])
    with pytest.raises(ModesError, match="mode 1 .*non-finite"):
        check_passive([mode(float("nan"), 0.1)])


def test_check_steps_limits():
    """The step count and the record memory against the documented limits."""
    from orchestrator.commands import MAX_RECORD_BYTES, MAX_STEPS, CliError, check_steps

    assert check_steps(10.0, 1e-3, 45) == 10000
    with pytest.raises(CliError, match="allowed at most 1e\\+08 steps"):
        check_steps(MAX_STEPS * 1e-3 * 1.01, 1e-3, 1)
    rows = MAX_RECORD_BYTES / (8 * 100)  # just beyond the memory limit at 100 columns
    with pytest.raises(CliError, match="GB of memory"):
        check_steps(rows * 1e-3 * 1.01, 1e-3, 100)
    with pytest.raises(CliError, match="inf steps"):
        check_steps(1e308, 1e-300, 1)


def test_validate_lists_algebraic_loops(tmp_path):
    """validate's loop report is the master's plan: a self-loop through a
    direct-feedthrough FMU is listed, one through a state output is not."""
    from test_plan import FEEDTHROUGH, STATE, _system

    from orchestrator.commands.validate import algebraic_loops

    system, _ = _system(tmp_path, {"a": STATE, "b": FEEDTHROUGH},
                        [("a", "y", "a", "u"), ("b", "y", "b", "u")])
    assert algebraic_loops(system) == ["b"]
    (tmp_path / "2").mkdir()
    system, _ = _system(tmp_path / "2", {"a": STATE, "b": FEEDTHROUGH}, [("a", "y", "b", "u")])
    assert algebraic_loops(system) == []


def test_validate_leaves_nothing_behind(fmu_dir, tmp_path):
    """validate unpacks an .ssp into a temporary folder and removes it:
    nothing in the FMU cache, nothing left in TMPDIR."""
    ssp = tmp_path / "s.ssp"
    res = shimmy("export-ssp", "--fmu-dir", fmu_dir, ssp, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    cache, tmp = tmp_path / "cache", tmp_path / "tmp"
    cache.mkdir()
    tmp.mkdir()
    env = dict(os.environ, PYTHONWARNINGS="ignore", SHIMMY_CACHE_DIR=str(cache), TMPDIR=str(tmp))
    res = subprocess.run([sys.executable, "-m", "orchestrator.cli", "validate", "--json",
                          str(ssp)], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["algebraic_loops"] == []
    assert list(cache.iterdir()) == [] and list(tmp.iterdir()) == []


def test_validate_refuses_an_archive_too_large_to_unpack(tmp_path, monkeypatch):
    """The unpacked size (the zip directory's file sizes) is checked before
    anything is unpacked."""
    import zipfile

    from orchestrator.commands import CliError, validate

    path = tmp_path / "big.ssp"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", "x" * 5000)  # 5 kB unpacked, tiny packed
    monkeypatch.setattr(validate, "MAX_EXTRACT_BYTES", 4000)
    with pytest.raises(CliError, match=r"big\.ssp: unpacks to 5e-06 GB: allowed at most"):
        validate._check_archive(str(path))
    monkeypatch.setattr(validate, "MAX_EXTRACT_BYTES", 5000)
    validate._check_archive(str(path))  # at the limit: allowed
