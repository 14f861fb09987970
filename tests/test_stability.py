"""Stability map: eigenvalues of the assembled linear
system against speed, labelled and tracked modes, the low-speed shimmy
flag, and the ``shimmy stability`` command."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from orchestrator.analysis.monolithic import linear_system
from orchestrator.analysis.stability import (
    DEFAULT_SPEEDS_KMH,
    StabilityError,
    eigen_analysis,
    stability_map,
)

SUSPENSION_LABELS = {"wheel_hop", "wheel_longitudinal", "wheel_camber", "steer"}


@pytest.fixture(scope="module")
def smap():
    return stability_map()


def test_eigenvalues_equal_those_of_the_linear_system():
    v = 120.0
    an = eigen_analysis(speed_kmh=v)
    ref = np.linalg.eigvals(linear_system(speed=v / 3.6).A)
    got = np.array([m["eigenvalue"] for m in an["modes"]])
    # Every reported mode is an eigenvalue, and every eigenvalue with
    # Im >= 0 is reported once.
    up = ref[ref.imag >= -1e-9 * np.abs(ref).max()]
    assert len(got) == len(up)
    for s in up:
        assert np.min(np.abs(got - s)) <= 1e-8 * abs(s)
    for m in an["modes"]:
        s = m["eigenvalue"]
        assert m["frequency_hz"] == pytest.approx(abs(s) / (2 * np.pi))
        assert m["damping_ratio"] == pytest.approx(-s.real / abs(s))


def test_modes_tracked_labelled_and_finite(smap):
    assert list(smap["speeds_kmh"]) == list(DEFAULT_SPEEDS_KMH)
    n = len(smap["speeds_kmh"])
    labels = {t["label"] for t in smap["tracks"]}
    assert SUSPENSION_LABELS <= labels
    assert "tire_relaxation" in labels
    for t in smap["tracks"]:
        assert t["label"] and t["phase"] and t["id"].startswith("mode_")
        present = np.isfinite(t["frequency_hz"])
        # With the shipped data every mode persists over the whole range.
        assert present.sum() == n, t["id"]
        assert np.all(np.isfinite(t["damping_ratio"][present]))
        assert np.all(np.abs(t["damping_ratio"][present]) <= 1.0 + 1e-12)
    # Tracking by MAC keeps a mode's frequency continuous from one speed to
    # the next (no jumps between neighbouring modes).
    for t in smap["tracks"]:
        f = t["frequency_hz"]
        if f.max() < 60:
            jumps = np.abs(np.diff(f)) / np.maximum(f[:-1], 1.0)
            assert jumps.max() < 0.5, (t["id"], t["label"])
    # Wheel hop in the 11-14 Hz band and the wheel longitudinal pair near
    # 21 Hz (the paper's 22 Hz standing modes, softer rolling).
    hop = [t for t in smap["tracks"] if t["label"] == "wheel_hop"]
    assert any(12.0 < np.nanmean(t["frequency_hz"]) < 15.0 for t in hop)
    lon = [t for t in smap["tracks"] if t["label"] == "wheel_longitudinal"]
    assert {t["phase"] for t in lon} >= {"in_phase", "out_of_phase"}
    assert all(19.0 < np.nanmean(t["frequency_hz"]) < 24.0 for t in lon)


def test_low_speed_shimmy_is_flagged(smap):
    """Hands-off, the steer mode (steering wheel turning with rack and road
    wheels against the tires' lateral relaxation) has negative damping at
    low speed: the classic low-speed shimmy, 1.5-2.7 Hz."""
    bad = smap["unstable"]
    assert bad, "no negative damping flagged"
    steer = [u for u in bad if u["label"] == "steer"]
    assert len(steer) == 1 and len(bad) == 1
    u = steer[0]
    assert u["speed_range_kmh"][0] == DEFAULT_SPEEDS_KMH[0]
    assert 25.0 <= u["onset_kmh"] <= 60.0
    assert u["min_damping_ratio"] < 0
    assert 1.0 < u["frequency_hz"][0] <= u["frequency_hz"][1] < 3.0
    assert smap["stable_above_kmh"] == pytest.approx(u["onset_kmh"])
    # Every mode is stable at 120 km/h (the main job's speed).
    j = list(smap["speeds_kmh"]).index(120.0)
    assert all(t["damping_ratio"][j] > 0 for t in smap["tracks"])
    # The onset is a zero crossing of that mode's damping.
    t = next(t for t in smap["tracks"] if t["id"] == u["mode"])
    for dv, sign in ((-0.5, -1), (0.5, 1)):
        an = eigen_analysis(speed_kmh=u["onset_kmh"] + dv)
        zs = [m["damping_ratio"] for m in an["modes"]
              if m["label"] == "steer" and 1.0 < m["frequency_hz"] < 3.0]
        assert len(zs) == 1 and np.sign(zs[0]) == sign, (dv, zs)
    assert t["unstable"]


def test_hands_on_driver_changes_the_map():
    """A case override reaches the steering model: a driver's hands
    (stiffness and damping on the wheel) remove the low-speed instability."""
    from orchestrator.shimmy.system import case_parameters

    case = case_parameters()
    case["steering"] = {"steering.hand_stiffness_Nm_per_rad": 30.0,
                        "steering.hand_damping_Nms_per_rad": 1.5,
                        "steering.hand_inertia_kgm2": 0.02}
    res = stability_map(speeds_kmh=[10, 20, 30], case=case)
    assert not res["unstable"], res["unstable"]
    assert res["stable_above_kmh"] is None


def test_bad_speeds():
    for bad in ([0.0], [-10.0], [float("nan")], [], ["abc"]):
        with pytest.raises(StabilityError, match="speed"):
            stability_map(speeds_kmh=bad)


def _shimmy(*args, cwd):
    env = dict(os.environ, PYTHONWARNINGS="ignore", MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *map(str, args)],
                          cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_cli_stability_json(tmp_path):
    res = _shimmy("stability", "--json", "--speeds", "10:30:10", "60", "120",
                  "--out", tmp_path / "out", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert {"speeds_kmh", "modes", "unstable", "stable_above_kmh", "png"} <= set(doc)
    assert doc["speeds_kmh"] == [10.0, 20.0, 30.0, 60.0, 120.0]
    for m in doc["modes"]:
        assert {"id", "label", "phase", "frequency_hz", "damping_ratio", "unstable"} <= set(m)
        assert len(m["frequency_hz"]) == len(doc["speeds_kmh"])
    assert [u["label"] for u in doc["unstable"]] == ["steer"]
    with open(doc["png"][0], "rb") as fh:
        assert fh.read(8) == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("speeds", [["-5"], ["nan"], ["abc"], ["30:10:5"], ["10:50:0"]])
def test_cli_stability_bad_speed(tmp_path, speeds):
    res = _shimmy("stability", "--no-plots", "--speeds", *speeds, cwd=tmp_path)
    assert res.returncode == 2, (res.stdout, res.stderr)
    assert "Traceback" not in res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "--speeds" in lines[0], res.stderr
