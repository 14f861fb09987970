"""Cross-engine check: libcosim, an independent C++
engine, runs the exported .ssp unchanged, and its steering torque equals the
orchestrator's ``--algorithm jacobi --extrapolation none`` run of the same
SSP at the same step (libcosim's fixed-step algorithm is that Jacobi scheme).

At the shipped default step, 1 ms, over 2 s: plain Jacobi of the shipped
system is stable on the FMUs' own coupling (the cut at the torsion bar)."""

from pathlib import Path

import numpy as np
import pytest

from orchestrator.cosim import master
from orchestrator.cosim.ssp import read_system, write_ssp
from orchestrator.cosim.system import Experiment
from orchestrator.shimmy.system import case_parameters, shimmy_system

pytest.importorskip("libcosimpy")

H = 1e-3
N = 2000  # 2 s
MODELS = ("Suspension", "Tire", "Road", "Steering")


@pytest.fixture(scope="module")
def ssp(fmu_paths, tmp_path_factory):
    from fmus.suspension.vehicle import load_vehicle

    s = shimmy_system({m: str(Path(fmu_paths[m]).resolve()) for m in MODELS},
                      load_vehicle(None), case_parameters(), Experiment(0.0, N * H, H))
    return write_ssp(s, tmp_path_factory.mktemp("xengine") / "shimmy.ssp")


def _libcosim(path, columns):
    """libcosim's values of ``instance.variable`` columns after each step."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_ssp_file(str(path))  # step: the SSP's osp annotation
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    where = []
    for col in columns:
        inst, var = col.split(".", 1)
        idx = ex.slave_index_from_instance_name(inst)
        vr = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}[var]
        where.append((idx, vr))
    out = np.empty((N, len(columns)))
    for k in range(N):
        assert ex.step(1)
        out[k] = [obs.last_real_values(idx, [vr])[0] for idx, vr in where]
    assert ex.status().current_time == round(N * H * 1e9)
    return out


def _deviation(ours, theirs, name):
    scale = np.max(np.abs(ours))
    assert scale > 1e-3, name  # a real signal, not two zero runs
    return np.max(np.abs(theirs - ours)) / scale


def test_libcosim_equals_orchestrator_jacobi(ssp, tmp_path):
    system = read_system(ssp, extract_dir=tmp_path)
    # Recorded as read after doStep, as libcosim's observer reads them: the
    # torsion-bar torque depends directly on the column angle.
    res = master.Master(system, algorithm="jacobi", extrapolation="none",
                        outputs=["steering.steering_torque"], consistent_outputs=False).run()
    ours = np.asarray(res["steering.steering_torque"])
    assert len(ours) == N + 1 and res.time[-1] == pytest.approx(N * H)
    theirs = _libcosim(ssp, ["steering.steering_torque"])[:, 0]
    ours = ours[1:]  # libcosim's values after each step: t = h, 2h, ..., N h
    assert np.all(np.isfinite(ours)) and np.max(np.abs(ours)) < 1e3  # bounded [N m]
    err = _deviation(ours, theirs, "steering_torque")
    print(f"libcosim vs orchestrator jacobi: max relative deviation {err:.2e}")
    # Both engines run the same arithmetic on the same FMUs; only the order
    # of float operations inside the engines may differ.
    assert err <= 1e-9, f"max relative deviation {err:.2e}"


FEEDTHROUGH = ["suspension.tie_rod_force_left", "tire_left.Fx", "steering.column_torque"]


def test_libcosim_observer_equals_outputs_as_read(ssp, tmp_path):
    """Direct-feedthrough outputs too: recorded as read after doStep
    (consistent_outputs=False) they equal libcosim's observer values; the
    default re-read at the recording point differs (it is the one
    consistent with the inputs at that time, see test_master)."""
    system = read_system(ssp, extract_dir=tmp_path)
    theirs = _libcosim(ssp, FEEDTHROUGH)
    for consistent in (False, True):
        m = master.Master(system, algorithm="jacobi", extrapolation="none",
                          outputs=FEEDTHROUGH, consistent_outputs=consistent)
        res = m.run()
        for i, col in enumerate(FEEDTHROUGH):
            err = _deviation(res[col][1:], theirs[:, i], col)
            if consistent:
                assert err > 1e-3, col
            else:
                assert err <= 1e-6, f"{col}: max relative deviation {err:.2e}"
