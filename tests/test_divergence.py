"""Divergence detection of the master: an unstable coupling stops the run as
incomplete with the variable, the time and what to try; stable runs never
trip it; the growth criterion on synthetic signals of known growth."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from fmus.suspension.vehicle import default_vehicle, set_value
from orchestrator.cosim import master as M
from orchestrator.cosim.master import Divergence, Master, MasterError
from orchestrator.cosim.system import Experiment
from orchestrator.shimmy.system import case_parameters, shimmy_system

CASE = case_parameters(120.0, "D", 40.0, 1)


def stiff_shaft_system(fmu_paths, stop, step):
    """The user's car: intermediate shaft at 1e5 N m/rad (shipped 2000).
    With plain Jacobi at a 10 ms step its coupling is unstable (measured:
    the rack force grows about tenfold every 50 ms from 0.1 s)."""
    veh = default_vehicle()
    set_value(veh, "steering.intermediate_shaft_Nm_per_rad", 1e5)
    return shimmy_system(fmu_paths, veh, CASE, Experiment(0.0, stop, step))


def test_unstable_coupling_stops_as_diverged(fmu_paths):
    system = stiff_shaft_system(fmu_paths, 0.5, 1e-2)
    res = Master(system, algorithm="jacobi").run()
    # the truth: the same run without the check, to the end
    free = Master(stiff_shaft_system(fmu_paths, 0.5, 1e-2), algorithm="jacobi",
                  divergence=False).run()
    assert free.complete
    # static wheel loads are ~4e3 N: 1e9 is far beyond any physical force
    assert np.max(np.abs(free.data)) > 1e9
    assert not res.complete
    f = res.failure
    assert isinstance(f, Divergence)
    assert 0.1 < f.time < 0.5
    assert str(f).startswith(f"diverged at t = {f.time:.9g} s (variable {f.variable}, value ")
    assert str(f).endswith("try a smaller --step or --algorithm gauss-seidel")
    assert f.variable in free.columns and f.component == ""
    # the reported value is what the unchecked run had in the last window
    j = free.columns.index(f.variable)
    k = int(round(f.time / 1e-2))
    assert f.value == np.max(np.abs(free.data[k - M.DIVERGENCE_WINDOW + 1:k + 1, j]))
    # partial results kept, identical to the unchecked run (the check only reads)
    assert res.time[-1] == pytest.approx(f.time)
    np.testing.assert_array_equal(res.data, free.data[:len(res.time)])
    d = res.summary()["failure"]
    assert d["kind"] == "diverged" and d["variable"] == f.variable


def test_the_hint_names_the_other_algorithm(fmu_paths):
    system = stiff_shaft_system(fmu_paths, 0.5, 1e-2)
    m = Master(system, algorithm="gauss-seidel", bounds={"suspension.F_rack": 1.0})
    res = m.run()
    assert isinstance(res.failure, Divergence)
    assert res.failure.variable == "suspension.F_rack"
    assert str(res.failure).endswith("--algorithm jacobi")


@pytest.mark.parametrize("algorithm, extrapolation, derivatives", [
    ("gauss-seidel", "quadratic", True),    # the shipped default
    ("jacobi", "none", False),              # plain Jacobi (libcosim, FMPy)
])
def test_stable_runs_never_trip(fmu_paths, algorithm, extrapolation, derivatives):
    system = shimmy_system(fmu_paths, None, CASE, Experiment(0.0, 10.0, 1e-3))
    res = Master(system, algorithm=algorithm, extrapolation=extrapolation,
                 input_derivatives=derivatives, outputs=["steering.steering_torque"]).run()
    assert res.complete, str(res.failure)
    assert res.time[-1] == pytest.approx(10.0)


def test_physical_bound_trips_and_is_checked(fmu_paths):
    system = shimmy_system(fmu_paths, None, CASE, Experiment(0.0, 0.1, 1e-3))
    free = Master(system, outputs=["suspension.x_left"]).run()
    peak = float(np.max(np.abs(free["suspension.x_left"])))
    assert peak > 0
    res = Master(system, outputs=["suspension.x_left"],
                 bounds={"suspension.x_left": peak / 2}).run()
    assert isinstance(res.failure, Divergence)
    assert res.failure.variable == "suspension.x_left" and res.failure.value > peak / 2
    with pytest.raises(MasterError, match="not an output"):
        Master(system, bounds={"suspension.nothing": 1.0})
    with pytest.raises(MasterError, match="must be > 0"):
        Master(system, bounds={"suspension.x_left": 0.0})


# ------------------------------------------------ the criterion on its own
def judge_signal(y, limit=math.inf):
    """Feed ``y`` (one value per step) through Master._judge as the loop
    does; the step at which it trips, or None."""
    w = SimpleNamespace(w_max=np.zeros(1), w_run=np.zeros(1),
                        w_streak=np.zeros(1, dtype=np.int64), w_count=0,
                        watch_limit=np.array([limit]), watch_names=["a.y"])
    for n, v in enumerate(y):
        w.w_max[0] = max(w.w_max[0], abs(v))
        if (n + 1) % M.DIVERGENCE_WINDOW == 0:
            try:
                Master._judge(w, float(n + 1))
            except M._Diverged:
                return n + 1
    return None


def test_growth_criterion_on_known_signals():
    n = np.arange(400)
    W = M.DIVERGENCE_WINDOW
    first = (M.DIVERGENCE_TRANSIENT + M.DIVERGENCE_STREAK) * W  # earliest possible trip
    # an oscillation amplified 1.4 per step (above 4^(1/5) = 1.32) trips as
    # soon as the streak can be complete after the transient
    assert judge_signal(np.cos(2.5 * n) * 1.4 ** n) == first
    # amplification 1.25 per step (below the threshold) never trips
    assert judge_signal(1.25 ** n[:200]) is None
    # bounded, constant, zero, and a step from zero mid-run: no trip
    assert judge_signal(np.sin(0.3 * n) * 5e3 + 4e3) is None
    assert judge_signal(np.zeros(400)) is None
    assert judge_signal(np.where(n > 100, 7.0, 0.0)) is None
    # a response from rest rising like t^4 (below p = 4.8) does not trip
    assert judge_signal(np.where(n > 100, (n - 100.0) ** 4, 0.0)) is None
    # ... but like t^8 it does: the documented limit of the criterion
    assert judge_signal(np.where(n > 100, (n - 100.0) ** 8, 0.0)) is not None
    # an absolute bound trips at the first window that exceeds it
    assert judge_signal(np.full(100, 3.0), limit=2.0) == W
