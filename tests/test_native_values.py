"""Variable values in the native loader's arrays (``native/loader.c``,
"Variable values in C"): fmi2Get*/fmi2Set* of inputs never enter Python.

Independent truths:

* the same FMU built without the native loader (pythonfmu's own binary,
  where every get and set runs the slave's Python code as before): the same
  calls give the same values bit for bit, gets right after sets included
  (the FEEDTHROUGH refresh);
* :meth:`fmus.framework.variables.Var.check` for the error message of a
  value the loader rejects (the message text the Python path produced);
* the slave's own variable dict, read in the process after a step.

Run in this process through FMPy (the host of the main job).
"""

from __future__ import annotations

import gc
import math

import numpy as np
import pytest
from fmu_helpers import Session

from fmus.framework.build import build_fmu
from fmus.framework.variables import FmuInputError

MODELS = ("Suspension", "Tire", "Steering", "Road", "Excitation")


@pytest.fixture(scope="module")
def pure_paths(tmp_path_factory):
    """The FMUs built without the native loader (pythonfmu's binary only)."""
    out = tmp_path_factory.mktemp("pure_fmus")
    return {m: build_fmu(m, out, native_loader=False) for m in MODELS}


class Unit(Session):
    """One FMPy instance, logging off, with its log records collected."""

    def __init__(self, path, name):
        super().__init__(path, name, logging_on=False)
        self.vars = self.var

    def vrs(self, causality=None, kind="Real"):
        return [v.valueReference for v in self.md.modelVariables
                if v.type == kind and (causality is None or v.causality == causality)]

    def start(self):
        self.init()


def _bits(x):
    return np.asarray(x, dtype=float).view(np.uint64)


def _inputs(unit, rng):
    """In-range values for every Real input (small: the linear FMUs stay
    near their operating point; speeds positive)."""
    out = []
    for vr in unit.vrs("input"):
        name = next(v.name for v in unit.md.modelVariables if v.valueReference == vr)
        out.append(30.0 + rng.random() if "speed" in name else 1e-3 * rng.standard_normal())
    return out


@pytest.mark.parametrize("model", MODELS)
def test_get_set_same_bits_as_python_path(model, fmu_paths, pure_paths, monkeypatch):
    """Sets, gets right after them (FEEDTHROUGH refresh), steps and gets of
    every Real, Integer and Boolean through the loader's arrays equal the
    pythonfmu-only build bit for bit (the arithmetic is the same Python
    code: any difference is a stale or lost value, so no tolerance).  The
    LTI fast path (steps in C, other arithmetic order) is off here
    (``SHIMMY_FMU_LTI=0``); tests/test_lti_fast_path.py compares it with
    the Python path to round-off."""
    monkeypatch.setenv("SHIMMY_FMU_LTI", "0")
    native, pure = Unit(fmu_paths[model], "native"), Unit(pure_paths[model], "pure")
    try:
        for u in (native, pure):
            u.start()
        rng = np.random.default_rng(7)
        ins, reals = native.vrs("input"), native.vrs()
        ints, bools = native.vrs(kind="Integer"), native.vrs(kind="Boolean")
        h = 1e-3
        for k in range(30):
            vals = _inputs(native, rng)
            half = slice(0, max(1, len(ins) // 2))
            for u in (native, pure):
                if ins:
                    u.fmu.setReal(ins, vals)
            got = [_bits(u.fmu.getReal(reals)) for u in (native, pure)]
            assert (got[0] == got[1]).all(), f"get after set, step {k}"
            if ins:  # a second set of only some inputs, then a get
                for u in (native, pure):
                    u.fmu.setReal(ins[half], [2.0 * x for x in vals[half]])
                got = [_bits(u.fmu.getReal(reals)) for u in (native, pure)]
                assert (got[0] == got[1]).all(), f"get after a partial set, step {k}"
            for u in (native, pure):
                u.fmu.doStep(k * h, h)
            got = [_bits(u.fmu.getReal(reals)) for u in (native, pure)]
            assert (got[0] == got[1]).all(), f"get after doStep {k}"
            if ints:
                assert native.fmu.getInteger(ints) == pure.fmu.getInteger(ints)
            if bools:
                assert native.fmu.getBoolean(bools) == pure.fmu.getBoolean(bools)
    finally:
        native.close()
        pure.close()


def _slave(instance_name):
    """The Python slave object of an instance in this process."""
    found = [o for o in gc.get_objects()
             if type(o).__name__ in MODELS and getattr(o, "instance_name", None) == instance_name
             and hasattr(o, "real")]
    assert len(found) == 1, found
    return found[0]


def test_python_view_is_the_hosts_values(fmu_paths):
    """What the host reads through the loader is the slave's own dict after
    a step (outputs) and what the host set (inputs), bit for bit; the
    slave's numpy view holds the same numbers."""
    u = Unit(fmu_paths["Tire"], "tire_view")
    try:
        u.start()
        slave = _slave("tire_view")
        assert slave._native, "the loader did not bind its arrays"
        ins = u.vrs("input")
        rng = np.random.default_rng(3)
        for k in range(5):
            vals = _inputs(u, rng)
            u.fmu.setReal(ins, vals)
            u.fmu.doStep(k * 1e-3, 1e-3)
        reals = u.vrs()
        host = u.fmu.getReal(reals)
        by_vr = {sv.valueReference: sv.name for sv in u.md.modelVariables}
        dict_vals = [slave.values[by_vr[vr]] for vr in reals]
        assert (_bits(host) == _bits(dict_vals)).all()
        assert all(_bits(u.fmu.getReal([vr]))[0] == _bits([x])[0] for vr, x in zip(ins, vals))
        view = [slave.real[slave._pos[vr]] for vr in reals]
        assert (_bits(host) == _bits(view)).all()
    finally:
        u.close()


def _tire_var(name):
    from fmus.tire.fmu import VARIABLES
    return next(v for v in VARIABLES if v.name == name)


def _expected_message(var, x, instance):
    with pytest.raises(FmuInputError) as exc:
        var.check(x)
    return f"{instance}: {exc.value}"


def _rejected_values(rng):
    """Below the Tire's speed minimum (0): magnitudes over the whole double
    range (fixed and exponent notation of Python's repr, subnormals), and
    non-finite values."""
    fixed = [-0.1, -1.0, -123456.789, -1e-4, -1.5e-5, -1e15, -1e16, -2.5e22, -5e-324,
             -1e-300, -9007199254740993.0, -0.30000000000000004, -1e100]
    rand = list(-(10.0 ** rng.uniform(-320, 300, 150)) * rng.random(150))
    return fixed + [x for x in rand if x < 0] + [math.nan, math.inf, -math.inf]


def test_range_error_in_c_same_message(fmu_paths):
    """A rejected input set through the loader is fmi2Error, logged with
    logStatusError although loggingOn is off, with Var.check's message; the
    values before the bad one in the same call are kept, the bad one and
    the rest are not."""
    u = Unit(fmu_paths["Tire"], "tire_range")
    try:
        u.start()
        speed = u.vars["speed"].valueReference
        z = u.vars["z_road"].valueReference
        x_wc = u.vars["x_wc"].valueReference
        u.fmu.setReal([speed, x_wc], [30.0, 0.0])
        var = _tire_var("speed")
        rng = np.random.default_rng(11)
        for i, bad in enumerate(_rejected_values(rng)):
            u.records.clear()
            with pytest.raises(Exception, match="status 3"):
                u.fmu.setReal([z, speed, x_wc], [1e-3 * i, bad, 1.0])
            assert u.records == [(3, "logStatusError",
                                   _expected_message(var, bad, "tire_range"))], bad
            assert u.fmu.getReal([z, speed, x_wc]) == [1e-3 * i, 30.0, 0.0]
        # an input with an infinite range rejects only non-finite values
        u.records.clear()
        with pytest.raises(Exception, match="status 3"):
            u.fmu.setReal([z], [math.nan])
        assert u.records == [(3, "logStatusError",
                               _expected_message(_tire_var("z_road"), math.nan, "tire_range"))]
        u.fmu.doStep(0.0, 1e-3)  # the instance is usable afterwards
    finally:
        u.close()


def test_state_restore_includes_the_arrays(fmu_paths):
    """fmi2SetFMUstate puts back what the host reads through the loader:
    inputs and outputs as they were when the state was taken."""
    u = Unit(fmu_paths["Suspension"], "sus_state")
    try:
        u.start()
        ins, reals = u.vrs("input"), u.vrs()
        u.fmu.setReal(ins, [1.0] * len(ins))
        u.fmu.doStep(0.0, 1e-3)
        before = u.fmu.getReal(reals)
        state = u.fmu.getFMUstate()
        u.fmu.setReal(ins, [-2.0] * len(ins))
        u.fmu.doStep(1e-3, 1e-3)
        assert _bits(u.fmu.getReal(reals)).tolist() != _bits(before).tolist()
        u.fmu.setFMUstate(state)
        assert (_bits(u.fmu.getReal(reals)) == _bits(before)).all()
        u.fmu.freeFMUstate(state)
    finally:
        u.close()
