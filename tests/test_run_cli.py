"""`shimmy run` through the real command line in a subprocess, on the
session's pre-built FMUs (--fmu-dir) and a session cache dir."""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def cli_env(tmp_path_factory):
    env = dict(os.environ)
    env["SHIMMY_CACHE_DIR"] = str(tmp_path_factory.mktemp("shimmy_cache"))
    env["MPLBACKEND"] = "Agg"
    return env


def shimmy(env, *args, cwd=None):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", *args],
                          capture_output=True, text=True, env=env, cwd=cwd or ROOT,
                          timeout=300)


@pytest.fixture(scope="module")
def short_runs(fmu_dir, cli_env, tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    cosim = shimmy(cli_env, "--fmu-dir", str(fmu_dir), "--stop-time", "0.5", "--json",
                   "--out", str(out / "cosim"))
    mono = shimmy(cli_env, "--monolithic", "--stop-time", "0.5", "--json",
                  "--out", str(out / "mono"))
    return out, cosim, mono


def test_run_writes_files_and_summary(short_runs):
    out, p, _ = short_runs
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    for key in ("algorithm", "extrapolation", "step", "complete", "metrics", "files",
                "columns", "case", "wall_time_s", "order"):
        assert key in s
    assert s["complete"] is True and s["step"] == 1e-3
    m = s["metrics"]
    for key in ("accel_band_rms_rad_s2", "dominant_frequency_hz", "steering_torque_rms_Nm"):
        assert m[key] is not None and m[key] > 0
    for name in ("results.csv", "summary.json", "time.png", "spectrum.png"):
        assert (out / "cosim" / name).stat().st_size > 0
    assert json.loads((out / "cosim" / "summary.json").read_text())["complete"] is True
    rows = list(csv.reader(open(out / "cosim" / "results.csv")))
    assert rows[0][0] == "time" and "steering.steering_torque" in rows[0]
    assert len(rows) == 502
    assert "Traceback" not in p.stderr


def test_monolithic_has_same_columns(short_runs):
    out, p, q = short_runs
    assert q.returncode == 0, q.stderr
    a = list(csv.reader(open(out / "cosim" / "results.csv")))
    b = list(csv.reader(open(out / "mono" / "results.csv")))
    assert a[0] == b[0] and len(a) == len(b)
    s = json.loads(q.stdout)
    assert s["algorithm"] == "monolithic"
    # the two runs agree on the summary figure within a few percent
    ta = json.loads(p.stdout)["metrics"]["steering_torque_rms_Nm"]
    tb = s["metrics"]["steering_torque_rms_Nm"]
    assert abs(ta - tb) / tb < 0.05


def _torque_error(run_dir, mono_dir):
    """Relative RMS error of the steering-torque time series of a run against
    the monolithic run on the same grid."""
    def column(d):
        rows = list(csv.reader(open(d / "results.csv")))
        i = rows[0].index("steering.steering_torque")
        return [float(r[i]) for r in rows[1:]]
    a, b = column(run_dir), column(mono_dir)
    assert len(a) == len(b)
    num = sum((x - y) ** 2 for x, y in zip(a, b))
    return (num / sum(y * y for y in b)) ** 0.5


def test_no_input_derivatives_flag(short_runs, fmu_dir, cli_env, tmp_path):
    """--no-input-derivatives holds the Steering's column inputs instead: the
    summary says which FMUs got derivatives, and both runs stay close to the
    monolithic one, the interpolated one slightly closer."""
    out, p, q = short_runs
    held = shimmy(cli_env, "--fmu-dir", str(fmu_dir), "--stop-time", "0.5", "--json",
                  "--no-plots", "--no-input-derivatives", "--out", str(tmp_path))
    assert held.returncode == 0, held.stderr
    s, sh = json.loads(p.stdout), json.loads(held.stdout)
    assert s["input_derivatives"] == {"steering": 2}
    assert sh["input_derivatives"] == {}
    assert "steering.column_rate" in sh["evaluation_point"]
    assert "steering.column_rate" not in s["evaluation_point"]
    ea = _torque_error(out / "cosim", out / "mono")
    eb = _torque_error(tmp_path, out / "mono")
    # Measured 0.201 % (cubic column) and 0.209 % (held) over these 0.5 s,
    # the start transient included (0.072 % / 0.0895 % over 10 s in the
    # README's accuracy table); 0.5 % leaves room for platform round-off
    # while failing on any coupling error, which shows up at whole percents.
    assert ea < 5e-3 and eb < 5e-3, (ea, eb)
    # Deterministic runs: the cubic column motion is the closer one.
    assert ea < eb, (ea, eb)


def test_human_summary(fmu_dir, cli_env, tmp_path):
    p = shimmy(cli_env, "--fmu-dir", str(fmu_dir), "--stop-time", "0.2", "--no-plots",
               "--out", str(tmp_path), "--progress")
    assert p.returncode == 0, p.stderr
    assert "13-18 Hz" in p.stdout and "dominant frequency" in p.stdout
    assert "steering-torque RMS" in p.stdout
    assert "%" in p.stderr  # the progress bar


@pytest.mark.parametrize("args, option", [
    (["--road-class", "Z"], "--road-class"),
    (["--step", "0"], "--step"),
    (["--step=-1e-3"], "--step"),
    (["--speed-kmh", "nan"], "--speed-kmh"),
    (["--speed-kmh=-10"], "--speed-kmh"),
    (["--unbalance-g=-1"], "--unbalance-g"),
    (["--stop-time", "0"], "--stop-time"),
    (["--algorithm", "newton"], "--algorithm"),
    (["--vehicle", "does_not_exist.toml"], "does_not_exist.toml"),
    (["--stop-time", "0.0105"], "multiple"),
])
def test_bad_values_exit_2(cli_env, fmu_dir, tmp_path, args, option):
    p = shimmy(cli_env, "--fmu-dir", str(fmu_dir), "--out", str(tmp_path), *args)
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert option in p.stderr
    assert "Traceback" not in p.stderr
    if option.startswith("--") and option != "--algorithm":
        assert "allowed" in p.stderr or "one of" in p.stderr


def test_garbled_vehicle_exit_2(cli_env, fmu_dir, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle\nname = 3\n")
    p = shimmy(cli_env, "--fmu-dir", str(fmu_dir), "--vehicle", str(bad), "--out",
               str(tmp_path))
    assert p.returncode == 2 and "bad.toml" in p.stderr and "Traceback" not in p.stderr


def test_run_any_ssp(fmu_dir, cli_env, tmp_path):
    """--system runs an exported SSP (generic outputs) and gives the same
    steering torque as the shipped system."""
    ssp = tmp_path / "shimmy.ssp"
    e = subprocess.run([sys.executable, "-m", "orchestrator.cli", "export-ssp", str(ssp),
                        "--fmu-dir", str(fmu_dir), "--stop-time", "0.2"],
                       capture_output=True, text=True, env=cli_env, cwd=ROOT, timeout=300)
    assert e.returncode == 0 and ssp.exists(), e.stderr
    p = shimmy(cli_env, "--system", str(ssp), "--json", "--no-plots", "--out",
               str(tmp_path / "ssp"))
    assert p.returncode == 0, p.stderr
    q = shimmy(cli_env, "--fmu-dir", str(fmu_dir), "--stop-time", "0.2", "--json",
               "--no-plots", "--out", str(tmp_path / "shipped"))
    a, b = json.loads(p.stdout), json.loads(q.stdout)
    assert a["stop_time"] == pytest.approx(0.2)
    assert a["metrics"]["steering_torque_rms_Nm"] == pytest.approx(
        b["metrics"]["steering_torque_rms_Nm"], rel=1e-9)
