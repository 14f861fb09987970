"""Transfer path wheel Fx -> steering torque: the python-control FRF of the
linear model against an H1 estimate from a co-simulation through the FMUs,
excited by the Excitation FMU's broadband multisine on the tires' Fx_ext
(within 1 dB and 10 deg over 5-40 Hz where coherence > 0.95)."""

import numpy as np
import pytest

from orchestrator.analysis.transfer import estimate_frf, transfer_paths
from orchestrator.cosim.master import Master
from orchestrator.cosim.system import Component, Connection, Experiment
from orchestrator.shimmy.system import case_parameters, shimmy_system

PERIOD = 4.096   # s: the multisine period = one Welch segment at 1 kHz
N_PERIODS = 5    # the first is dropped as transient


@pytest.mark.parametrize("pattern", ["anti_phase", "left"])
def test_cosim_frf_matches_python_control(fmu_paths, pattern):
    h = 1e-3
    case = case_parameters(120.0, "none", 0.0)
    system = shimmy_system(fmu_paths, None, case, Experiment(0.0, N_PERIODS * PERIOD, h))
    system.components.append(Component("excitation", str(fmu_paths["Excitation"]),
                                       {"pattern": pattern, "rms": 100.0, "f_min": 1.0,
                                        "f_max": 60.0, "period": PERIOD, "seed": 3}))
    system.connections += [Connection("excitation", "F_left", "tire_left", "Fx_ext"),
                           Connection("excitation", "F_right", "tire_right", "Fx_ext")]
    out = ["excitation.F_left", "steering.steering_torque"]
    res = Master(system, outputs=out).run()
    assert res.complete, res.failure
    n0 = int(round(PERIOD / h))
    t = res.time[n0:]
    u = res["excitation.F_left"][n0:]
    y = res["steering.steering_torque"][n0:]
    # Rectangular window over whole periods: the lines are exact Welch bins.
    f, H, coh = estimate_frf(t[:-1], u[:-1], y[:-1], nperseg=n0, window="boxcar",
                             overlap=0.0)
    ref = transfer_paths(None, 120.0, f_hz=f)["H"][pattern]["steering.steering_torque"]
    band = (f >= 5.0) & (f <= 40.0) & (coh > 0.95)
    assert band.sum() > 100  # most of the 5-40 Hz lines are usable
    db = 20 * np.log10(np.abs(H[band]) / np.abs(ref[band]))
    deg = np.degrees(np.angle(H[band] / ref[band]))
    print(f"{pattern}: max |dB| {np.abs(db).max():.3f}, max |deg| {np.abs(deg).max():.2f} "
          f"over {band.sum()} lines")
    assert np.abs(db).max() <= 1.0
    assert np.abs(deg).max() <= 10.0
