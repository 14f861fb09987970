"""Host safety: every misuse of an FMU through its FMI 2.0 C interface is
fmi2Error (status 3), never a crash or fmi2Fatal, and the instance is
usable afterwards.

Each FMU is driven through ctypes against its ``binaries/linux64/<id>.so``
(the native loader, forwarding to pythonfmu) in a child process: this file
is also the driver (``python test_host_safety.py``, cases on stdin, one JSON
line per case on stdout), so a crash shows up as a dead child and the case
it was running, not as a dead test session.  One child runs every case of
one FMU, each on fresh instances; the tests then assert on its answers.

"Usable afterwards" means: a following getReal of every Real output returns
fmi2OK with finite values, and so does a valid doStep and a second getReal.
Variables are picked from the modelDescription by causality and type, never
by name (the FMUs' interfaces change).
"""

from __future__ import annotations

import ctypes
import json
import math
import struct
import subprocess
import sys
import traceback

OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4
H = 1e-3  # [s] the valid step of the cases

# ----------------------------------------------------------------- driver
# (runs in the child: standard library, ctypes and fmpy's logger proxy only)


class Driver:
    """One FMU's loader library, called through ctypes."""

    def __init__(self, spec):
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )
        from fmpy.logging import addLoggerProxy

        self.spec = spec
        self.lib = ctypes.CDLL(spec["so"])
        self.log = []
        vp, u, sz = ctypes.c_void_p, ctypes.c_uint, ctypes.c_size_t
        d, i = ctypes.c_double, ctypes.c_int
        P = ctypes.POINTER
        sigs = {
            "fmi2Instantiate": (vp, [ctypes.c_char_p, i, ctypes.c_char_p, ctypes.c_char_p, vp,
                                     i, i]),
            "fmi2FreeInstance": (None, [vp]),
            "fmi2SetupExperiment": (i, [vp, i, d, d, i, d]),
            "fmi2EnterInitializationMode": (i, [vp]),
            "fmi2ExitInitializationMode": (i, [vp]),
            "fmi2Terminate": (i, [vp]),
            "fmi2Reset": (i, [vp]),
            "fmi2GetReal": (i, [vp, P(u), sz, P(d)]),
            "fmi2GetInteger": (i, [vp, P(u), sz, P(i)]),
            "fmi2GetBoolean": (i, [vp, P(u), sz, P(i)]),
            "fmi2GetString": (i, [vp, P(u), sz, P(ctypes.c_char_p)]),
            "fmi2SetReal": (i, [vp, P(u), sz, P(d)]),
            "fmi2SetInteger": (i, [vp, P(u), sz, P(i)]),
            "fmi2SetString": (i, [vp, P(u), sz, P(ctypes.c_char_p)]),
            "fmi2DoStep": (i, [vp, d, d, i]),
            "fmi2GetFMUstate": (i, [vp, P(vp)]),
            "fmi2SetFMUstate": (i, [vp, vp]),
            "fmi2FreeFMUstate": (i, [vp, P(vp)]),
            "fmi2SerializedFMUstateSize": (i, [vp, vp, P(sz)]),
            "fmi2SerializeFMUstate": (i, [vp, vp, ctypes.c_char_p, sz]),
            "fmi2DeSerializeFMUstate": (i, [vp, ctypes.c_char_p, sz, P(vp)]),
        }
        for name, (res, args) in sigs.items():
            f = getattr(self.lib, name)
            f.restype, f.argtypes = res, args
        self.f = {name[4:]: getattr(self.lib, name) for name in sigs}

        def logger(env, instance, status, category, message):
            self.log.append([status, (category or b"").decode(),
                             (message or b"").decode(errors="replace")])

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(cb))
        self.cb = cb

    # ---- small wrappers
    def instantiate(self, name="i", guid=None, resources="default", logging=False):
        guid = self.spec["guid"] if guid is None else guid
        res = self.spec["resources"] if resources == "default" else resources
        c = self.f["Instantiate"](name.encode(), 1, None if guid is False else guid.encode(),
                                  None if res is None else res.encode(),
                                  ctypes.cast(ctypes.byref(self.cb), ctypes.c_void_p), 0,
                                  int(logging))
        return c

    def init(self, c, params=()):
        st = [self.f["SetupExperiment"](c, 0, 0.0, 0.0, 0, 0.0),
              self.f["EnterInitializationMode"](c)]
        for vr, x in params:
            st.append(self.set_real(c, [vr], [x]))
        st.append(self.f["ExitInitializationMode"](c))
        if any(s != OK for s in st):
            raise RuntimeError(f"initialization failed: {st} {self.log[-3:]}")
        return c

    def ready(self, name="i", logging=False):
        c = self.instantiate(name, logging=logging)
        if not c:
            raise RuntimeError(f"fmi2Instantiate returned NULL: {self.log[-3:]}")
        return self.init(c)

    @staticmethod
    def _arr(ctype, xs):
        return (ctype * max(1, len(xs)))(*xs)

    def get_real(self, c, vrs):
        out = (ctypes.c_double * max(1, len(vrs)))()
        st = self.f["GetReal"](c, self._arr(ctypes.c_uint, vrs), len(vrs), out)
        return st, list(out)[:len(vrs)]

    def set_real(self, c, vrs, xs):
        return self.f["SetReal"](c, self._arr(ctypes.c_uint, vrs), len(vrs),
                                 self._arr(ctypes.c_double, xs))

    def outputs(self, c):
        return self.get_real(c, self.spec["real_outputs"])

    def usable(self, c, t):
        """[getReal status, all finite, doStep status, getReal status, all finite]"""
        st1, y1 = self.outputs(c)
        st2 = self.f["DoStep"](c, t, H, 1)
        st3, y2 = self.outputs(c)
        return [st1, all(map(math.isfinite, y1)), st2, st3, all(map(math.isfinite, y2))]

    def moving_inputs(self, c):
        """Set every Real input to a value well inside its range, so that the
        state moves (a rest state would hide a reset)."""
        vrs = [vr for vr, lo, hi in self.spec["real_inputs"]]
        xs = [_inside(lo, hi) for vr, lo, hi in self.spec["real_inputs"]]
        return self.set_real(c, vrs, xs) if vrs else OK

    def state(self, c):
        s = ctypes.c_void_p()
        st = self.f["GetFMUstate"](c, ctypes.byref(s))
        return st, s

    def serialize(self, c, s):
        n = ctypes.c_size_t()
        st = self.f["SerializedFMUstateSize"](c, s, ctypes.byref(n))
        buf = ctypes.create_string_buffer(n.value)
        st2 = self.f["SerializeFMUstate"](c, s, buf, n.value)
        return [st, st2], buf.raw

    def deserialize(self, c, blob):
        s = ctypes.c_void_p()
        st = self.f["DeSerializeFMUstate"](c, blob, len(blob), ctypes.byref(s))
        return st, s

    def errors_logged(self, since):
        return [m for m in self.log[since:] if m[0] == ERROR]


def _inside(lo, hi):
    """A value inside [lo, hi] away from zero and from the bounds."""
    if lo is not None and hi is not None:
        return lo + 0.3 * (hi - lo)
    if lo is not None:
        return lo + 0.01 + abs(lo) * 0.3
    if hi is not None:
        return hi - 0.01 - abs(hi) * 0.3
    return 0.01


def _fnv1a(data, h=14695981039346656037):
    for b in data:
        h = ((h ^ b) * 1099511628211) & 0xFFFFFFFFFFFFFFFF
    return h


def forged_blob(spec, payload):
    """A serialized-state blob with a valid loader header around
    ``payload``: what reaches the slave's own check of the contents."""
    tag = _fnv1a(spec["guid"].encode() + b"\0", _fnv1a(spec["model_id"].encode() + b"\0"))
    return b"SHIMMYS1" + struct.pack("<QQQ", tag, len(payload), _fnv1a(payload)) + payload


# ---- the cases: each returns a JSON-able result

def case_get_real_unknown_vr(d):
    c = d.ready()
    bad = d.spec["max_vr"] + 1000
    n = len(d.log)
    first = d.get_real(c, [bad])[0]
    second = d.get_real(c, [bad])[0]
    return {"status": [first, second], "usable": d.usable(c, 0.0),
            "logged": d.errors_logged(n)}


def case_get_integer_on_real(d):
    c = d.ready()
    vr = d.spec["real_outputs"][0]
    out = (ctypes.c_int * 1)()
    st = [d.f["GetInteger"](c, d._arr(ctypes.c_uint, [vr]), 1, out) for _ in range(2)]
    return {"status": st, "usable": d.usable(c, 0.0)}


def case_get_string_on_real(d):
    c = d.ready()
    out = (ctypes.c_char_p * 1)()
    st = d.f["GetString"](c, d._arr(ctypes.c_uint, d.spec["real_outputs"][:1]), 1, out)
    return {"status": [st], "usable": d.usable(c, 0.0)}


def case_get_real_on_other_type(d):
    c = d.ready()
    st = d.get_real(c, [d.spec["other_type_vr"]])[0]
    return {"status": [st], "usable": d.usable(c, 0.0)}


def case_get_real_null_arrays(d):
    c = d.ready()
    out = (ctypes.c_double * 1)()
    st = [d.f["GetReal"](c, None, 1, out),
          d.f["GetReal"](c, d._arr(ctypes.c_uint, d.spec["real_outputs"][:1]), 1, None)]
    return {"status": st, "usable": d.usable(c, 0.0)}


def case_set_real_output(d):
    c = d.ready()
    st = d.set_real(c, d.spec["real_outputs"][:1], [1.0])
    return {"status": [st], "usable": d.usable(c, 0.0)}


def case_set_real_input_nonfinite(d):
    c = d.ready()
    vr = d.spec["real_inputs"][0][0]
    st = [d.set_real(c, [vr], [x]) for x in (math.nan, math.inf, -math.inf)]
    # the input still holds a valid value: the step uses it
    return {"status": st, "usable": d.usable(c, 0.0)}


def case_set_real_input_out_of_range(d):
    c = d.ready()
    vr, lo, hi = d.spec["bounded_input"]
    x = hi + 1.0 + abs(hi) if hi is not None else lo - 1.0 - abs(lo)
    return {"status": [d.set_real(c, [vr], [x])], "usable": d.usable(c, 0.0)}


def case_set_parameter_nonfinite(d):
    c = d.instantiate()
    d.f["SetupExperiment"](c, 0, 0.0, 0.0, 0, 0.0)
    d.f["EnterInitializationMode"](c)
    vr = d.spec["real_parameters"][0]
    st = [d.set_real(c, [vr], [math.nan]), d.set_real(c, [vr], [math.inf])]
    st_exit = d.f["ExitInitializationMode"](c)
    return {"status": st, "exit": st_exit, "usable": d.usable(c, 0.0)}


def case_set_string_invalid(d):
    c = d.instantiate()
    d.f["SetupExperiment"](c, 0, 0.0, 0.0, 0, 0.0)
    d.f["EnterInitializationMode"](c)
    vrs = d._arr(ctypes.c_uint, [d.spec["string_parameter"]])
    st = [d.f["SetString"](c, vrs, 1, (ctypes.c_char_p * 1)(b"\xff\xfe")),
          d.f["SetString"](c, vrs, 1, (ctypes.c_char_p * 1)(None))]
    st_exit = d.f["ExitInitializationMode"](c)
    return {"status": st, "exit": st_exit, "usable": d.usable(c, 0.0)}


def case_deserialize_garbage(d):
    c = d.ready()
    d.f["DoStep"](c, 0.0, H, 1)
    st_get, s = d.state(c)
    (st_sz, st_ser), blob = d.serialize(c, s)
    payload = b'{"values": {}, "initialized": true, "arrays": {}}'
    st = [d.deserialize(c, b"garbage" * 9)[0],           # no header
          d.deserialize(c, b"garbage" * 9)[0],           # twice
          d.deserialize(c, blob[:-1])[0],                # truncated
          d.deserialize(c, blob[:40] + bytes([blob[40] ^ 1]) + blob[41:])[0],  # corrupted
          d.deserialize(c, forged_blob(d.spec, b"not json"))[0],
          d.deserialize(c, forged_blob(d.spec, payload))[0]]  # JSON, not this FMU's
    # the good blob still works afterwards
    st_ok, s2 = d.deserialize(c, blob)
    st_set = d.f["SetFMUstate"](c, s2)
    return {"status": st, "valid": [st_get, st_sz, st_ser, st_ok, st_set],
            "usable": d.usable(c, H)}


def case_state_foreign_pointer(d):
    c = d.ready()
    junk = ctypes.create_string_buffer(b"\x01" * 64)
    foreign = ctypes.cast(junk, ctypes.c_void_p)
    n = ctypes.c_size_t()
    st_get, s = d.state(c)
    d.f["FreeFMUstate"](c, ctypes.byref(ctypes.c_void_p(s.value)))
    st = [d.f["SetFMUstate"](c, foreign),
          d.f["SetFMUstate"](c, None),
          d.f["SetFMUstate"](c, s),                     # freed already
          d.f["SerializedFMUstateSize"](c, foreign, ctypes.byref(n)),
          d.f["FreeFMUstate"](c, ctypes.byref(ctypes.c_void_p(foreign.value)))]
    return {"status": st, "valid": [st_get], "usable": d.usable(c, 0.0)}


def case_null_resource_location(d):
    n = len(d.log)
    c = d.instantiate(resources=None)
    warned = [m for m in d.log[n:] if m[0] == WARNING and m[1] == "logStatusWarning"]
    if not c:
        return {"instantiated": False, "log": d.log[n:]}
    d.init(c)
    return {"instantiated": True, "warned": bool(warned), "usable": d.usable(c, 0.0)}


def case_wrong_guid(d):
    n = len(d.log)
    wrong = "{00000000-0000-0000-0000-000000000000}"
    c = d.instantiate(guid=wrong)
    logged = d.errors_logged(n)
    c_null_guid = d.instantiate(guid=False)
    good = d.ready()
    return {"instantiated": [bool(c), bool(c_null_guid)], "logged": logged, "wrong": wrong,
            "usable": d.usable(good, 0.0)}


def case_time_backwards(d):
    c = d.ready()
    st0 = d.f["DoStep"](c, 0.0, H, 1)
    st1 = d.f["DoStep"](c, H, H, 1)
    # 2 ms * 1e-6 = 2e-9 s back: above the 1e-9 s tolerance at |t| < 1 s
    st = [d.f["DoStep"](c, 0.0, H, 1),                # back to the start
          d.f["DoStep"](c, 2 * H * (1 - 1e-6), H, 1),  # a little back
          d.f["DoStep"](c, 5 * H, H, 1)]              # a jump forward
    return {"status": st, "valid": [st0, st1], "usable": d.usable(c, 2 * H)}


def case_running_sum_time(d):
    """FMPy's SSP master passes ``time += h``; ours ``t0 + n * h``: both are
    the end of the previous step up to rounding and must be accepted."""
    c = d.ready()
    t, st = 0.0, []
    h = 0.1 / 3  # not a binary fraction: the sum drifts from n * h
    for n in range(300):
        st.append(d.f["DoStep"](c, t if n % 2 else n * h, h, 1))
        t += h
    return {"status": sorted(set(st)), "drift": abs(t - 300 * h), "usable": d.usable(c, t)}


def case_step_after_terminate(d):
    c = d.ready()
    d.f["DoStep"](c, 0.0, H, 1)
    st_term = d.f["Terminate"](c)
    st = [d.f["DoStep"](c, H, H, 1)]
    if d.spec["real_inputs"]:
        st.append(d.set_real(c, [d.spec["real_inputs"][0][0]], [0.0]))
    after = d.outputs(c)
    st_reset = d.f["Reset"](c)
    d.init(c)
    return {"status": st, "valid": [st_term, after[0], st_reset],
            "finite": all(map(math.isfinite, after[1])), "usable": d.usable(c, 0.0)}


def case_step_before_init(d):
    c = d.instantiate()
    st = [d.f["DoStep"](c, 0.0, H, 1)]
    d.f["SetupExperiment"](c, 0, 0.0, 0.0, 0, 0.0)
    d.f["EnterInitializationMode"](c)
    st.append(d.f["DoStep"](c, 0.0, H, 1))
    st_exit = d.f["ExitInitializationMode"](c)
    st.append(d.f["ExitInitializationMode"](c))   # twice
    return {"status": st, "valid": [st_exit], "usable": d.usable(c, 0.0)}


def case_bad_step_size(d):
    c = d.ready()
    st = [d.f["DoStep"](c, 0.0, h, 1) for h in (0.0, -H, math.nan, math.inf)]
    st.append(d.f["DoStep"](c, math.nan, H, 1))
    return {"status": st, "usable": d.usable(c, 0.0)}


def case_free_then_call(d):
    c = d.ready()
    d.f["FreeInstance"](c)
    st = [d.f["DoStep"](c, 0.0, H, 1), d.get_real(c, d.spec["real_outputs"][:1])[0],
          d.f["DoStep"](None, 0.0, H, 1)]
    return {"status": st, "usable": d.usable(d.ready("again"), 0.0)}


def case_error_logged_with_logging_off(d):
    c = d.ready(logging=False)
    n = len(d.log)
    st = [d.get_real(c, [d.spec["max_vr"] + 7])[0]]   # caught by the loader
    if d.spec["real_inputs"]:
        st.append(d.set_real(c, [d.spec["real_inputs"][0][0]], [math.nan]))  # by the slave
    st.append(d.f["DoStep"](c, 0.5, H, 1))             # by the slave (time)
    return {"status": st, "log": d.log[n:]}


def _run_steps(d, c, t0, n):
    for k in range(n):
        if d.f["DoStep"](c, t0 + k * H, H, 1) != OK:
            raise RuntimeError(f"valid step failed: {d.log[-2:]}")
    return d.outputs(c)[1]


def case_failed_step_rollback(d):
    """Provoke a failing step (a huge step, else huge inputs); the instance
    must then continue bit for bit like one that never saw it."""
    a, b = d.ready("a"), d.ready("b")
    for c in (a, b):
        d.moving_inputs(c)
    y0 = d.outputs(a)[1]
    ya = _run_steps(d, a, 0.0, 3)
    _run_steps(d, b, 0.0, 3)
    attempts = []
    st = d.f["DoStep"](a, 3 * H, 1e6, 1)
    attempts.append(["h=1e6", st])
    if st == OK:
        return {"failed": False, "attempts": attempts,
                "finite": all(map(math.isfinite, d.outputs(a)[1]))}
    inputs = [vr for vr, lo, hi in d.spec["real_inputs"]]
    st_again = d.moving_inputs(a)
    y_after = d.outputs(a)[1]
    cont_a = _run_steps(d, a, 3 * H, 3)
    cont_b = _run_steps(d, b, 3 * H, 3)
    return {"failed": True, "attempts": attempts, "inputs": len(inputs),
            "moved": y0 != ya, "kept": y_after == ya, "same": cont_a == cont_b,
            "valid": [st_again], "usable": d.usable(a, 6 * H)}


def case_failed_step_huge_inputs(d):
    """Inputs at the largest finite value the range allows: a step either
    succeeds with finite outputs or fails and keeps the state."""
    a, b = d.ready("a"), d.ready("b")
    for c in (a, b):
        d.moving_inputs(c)
    ya = _run_steps(d, a, 0.0, 3)
    _run_steps(d, b, 0.0, 3)
    huge = [(vr, 1e300 if hi is None else hi) for vr, lo, hi in d.spec["real_inputs"]]
    st_set = d.set_real(a, [vr for vr, _ in huge], [x for _, x in huge])
    st_get, y_huge = d.outputs(a)
    st = d.f["DoStep"](a, 3 * H, H, 1)
    res = {"set": st_set, "get": st_get, "get_finite": all(map(math.isfinite, y_huge)),
           "step": st}
    if st == OK:
        res["finite"] = all(map(math.isfinite, d.outputs(a)[1]))
        return res
    d.moving_inputs(a)
    res.update(kept=d.outputs(a)[1] == ya, same=_run_steps(d, a, 3 * H, 3)
               == _run_steps(d, b, 3 * H, 3))
    return res


CASES = {name[5:]: f for name, f in globals().items() if name.startswith("case_")}


def _driver_main():
    spec = json.load(sys.stdin)
    d = Driver(spec)
    for name in spec["cases"]:
        print(json.dumps({"case": name, "started": True}), flush=True)
        n = len(d.log)
        try:
            res = CASES[name](d)
        except Exception:  # noqa: BLE001 - reported to the test, which fails on it
            res = {"exception": traceback.format_exc(), "log": d.log[n:][-5:]}
        print(json.dumps({"case": name, "result": res}), flush=True)


if __name__ == "__main__":
    _driver_main()
    sys.exit(0)

# ------------------------------------------------------------------ tests

import fmpy  # noqa: E402
import pytest  # noqa: E402

MODELS = ("Suspension", "Tire", "Road", "Steering", "Excitation")


def _spec(path, unzip):
    md = fmpy.read_model_description(str(path))
    fmpy.extract(str(path), str(unzip))
    mid = md.coSimulation.modelIdentifier
    v = md.modelVariables

    def num(x):
        return None if x is None or not math.isfinite(float(x)) else float(x)

    real_inputs = [[x.valueReference, num(x.min), num(x.max)] for x in v
                   if x.causality == "input" and x.type == "Real"]
    bounded = [r for r in real_inputs if r[1] is not None or r[2] is not None]
    other = [x.valueReference for x in v if x.type != "Real"]
    strings = [x.valueReference for x in v if x.type == "String" and x.causality == "parameter"]
    return {
        "so": str(unzip / "binaries" / "linux64" / f"{mid}.so"),
        "resources": (unzip / "resources").as_uri(),
        "guid": md.guid,
        "model_id": mid,
        "max_vr": max(x.valueReference for x in v),
        "real_outputs": [x.valueReference for x in v
                         if x.causality == "output" and x.type == "Real"],
        "real_inputs": real_inputs,
        "bounded_input": bounded[0] if bounded else None,
        "real_parameters": [x.valueReference for x in v
                            if x.causality == "parameter" and x.type == "Real"],
        "other_type_vr": other[0] if other else None,
        "string_parameter": strings[0] if strings else None,
    }


def _applies(case, spec):
    needs = {"set_real_input_nonfinite": spec["real_inputs"],
             "failed_step_huge_inputs": spec["real_inputs"],
             "set_real_input_out_of_range": spec["bounded_input"],
             "get_real_on_other_type": spec["other_type_vr"] is not None,
             "set_string_invalid": spec["string_parameter"] is not None}
    return bool(needs.get(case, True))


@pytest.fixture(scope="module")
def results(fmu_paths, tmp_path_factory):
    """model -> case -> the child's answer (all FMUs' children run at once)."""
    procs = {}
    for model in MODELS:
        spec = _spec(fmu_paths[model], tmp_path_factory.mktemp(f"safety_{model}"))
        spec["cases"] = [c for c in CASES if _applies(c, spec)]
        p = subprocess.Popen([sys.executable, __file__], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        p.stdin.write(json.dumps(spec))
        p.stdin.close()
        procs[model] = (p, spec)
    out = {}
    for model, (p, spec) in procs.items():
        stdout = p.stdout.read()
        stderr = p.stderr.read()
        rc = p.wait(timeout=300)
        got, started = {}, None
        for line in stdout.splitlines():
            msg = json.loads(line)
            if msg.get("started"):
                started = msg["case"]
            else:
                got[msg["case"]] = msg["result"]
                started = None
        out[model] = {"cases": got, "rc": rc, "crashed_in": started, "stderr": stderr[-3000:],
                      "spec": spec}
    return out


def _result(results, model, case):
    r = results[model]
    if case not in r["cases"]:
        if r["crashed_in"] is not None or case in r["spec"]["cases"]:
            raise AssertionError(f"{model}: the driver died (exit {r['rc']}) in case "
                                 f"{r['crashed_in']!r} before {case!r}:\n{r['stderr']}")
        pytest.skip(f"{model} has no variable this case needs")
    res = r["cases"][case]
    if "exception" in res:
        raise AssertionError(f"{model} {case}: the driver raised:\n{res['exception']}\n"
                             f"log: {res['log']}")
    return res


USABLE = [OK, True, OK, OK, True]

ERROR_CASES = ["get_real_unknown_vr", "get_integer_on_real", "get_string_on_real",
               "get_real_on_other_type", "get_real_null_arrays", "set_real_output",
               "set_real_input_nonfinite", "set_real_input_out_of_range",
               "set_parameter_nonfinite", "set_string_invalid", "deserialize_garbage",
               "state_foreign_pointer", "time_backwards", "step_after_terminate",
               "step_before_init", "bad_step_size", "free_then_call"]


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("case", ERROR_CASES)
def test_misuse_is_error_and_instance_stays_usable(results, model, case):
    res = _result(results, model, case)
    assert res["status"] and all(s == ERROR for s in res["status"]), res
    for s in res.get("valid", []):
        assert s == OK, res
    if "exit" in res:  # the rejected values were not kept: initialization works
        assert res["exit"] == OK, res
    if "finite" in res:
        assert res["finite"], res
    assert res["usable"] == USABLE, res


@pytest.mark.parametrize("model", MODELS)
def test_unknown_value_reference_is_named_in_the_log(results, model):
    res = _result(results, model, "get_real_unknown_vr")
    bad = str(results[model]["spec"]["max_vr"] + 1000)
    assert len(res["logged"]) == 2, res          # one message per call
    assert all(cat == "logStatusError" and bad in msg for _, cat, msg in res["logged"]), res


@pytest.mark.parametrize("model", MODELS)
def test_null_resource_location_falls_back_to_the_fmus_own(results, model):
    res = _result(results, model, "null_resource_location")
    assert res["instantiated"], res
    assert res["warned"], res                   # the host is told what was used
    assert res["usable"] == USABLE, res


@pytest.mark.parametrize("model", MODELS)
def test_wrong_guid_fails_instantiate_and_says_why(results, model):
    res = _result(results, model, "wrong_guid")
    guid = results[model]["spec"]["guid"]
    assert res["instantiated"] == [False, False], res
    assert any(guid in msg and res["wrong"] in msg and cat == "logStatusError"
               for _, cat, msg in res["logged"]), res
    assert res["usable"] == USABLE, res


@pytest.mark.parametrize("model", MODELS)
def test_running_sum_time_is_accepted(results, model):
    res = _result(results, model, "running_sum_time")
    # the test would not test anything if the two times were equal
    assert res["drift"] > 0, res
    assert res["status"] == [OK], res
    assert res["usable"] == USABLE, res


@pytest.mark.parametrize("model", MODELS)
def test_errors_reach_the_logger_with_logging_off(results, model):
    res = _result(results, model, "error_logged_with_logging_off")
    assert all(s == ERROR for s in res["status"]), res
    errors = [m for m in res["log"] if m[0] == ERROR]
    # one message per failed call, each in the declared category
    assert len(errors) == len(res["status"]), res
    assert all(cat == "logStatusError" and msg for _, cat, msg in errors), res
    assert "not a variable" in errors[0][2], res
    assert "t = 0.5" in errors[-1][2], res
    if len(res["status"]) == 3:  # the bad input is named with its value
        assert "nan" in errors[1][2], res


@pytest.mark.parametrize("model", MODELS)
def test_failed_step_keeps_the_state(results, model):
    """A huge step either works (finite outputs) or fails and leaves the
    state as before: the instance then continues bit for bit like one that
    never tried it (no tolerance: the same arithmetic on the same state)."""
    res = _result(results, model, "failed_step_rollback")
    if not res["failed"]:
        assert res["attempts"][-1][1] == OK and res["finite"], res
        return
    assert res["attempts"][-1][1] == ERROR, res
    assert res["moved"], res        # the state had left its start: a reset would show
    assert res["kept"] and res["same"], res
    assert res["valid"] == [OK] and res["usable"] == USABLE, res


def test_some_fmu_fails_a_step(results):
    """The rollback checks here are exercised: at least one FMU fails the
    huge step or the step with huge inputs (not every FMU does: some
    integrate exactly, some are closed-form in time)."""
    failed = [m for m in results
              if results[m]["cases"].get("failed_step_rollback", {}).get("failed")
              or results[m]["cases"].get("failed_step_huge_inputs", {}).get("step") == ERROR]
    assert failed, {m: [results[m]["cases"].get(c) for c in
                        ("failed_step_rollback", "failed_step_huge_inputs")] for m in results}


@pytest.mark.parametrize("model", MODELS)
def test_huge_inputs_never_give_non_finite_outputs(results, model):
    res = _result(results, model, "failed_step_huge_inputs")
    assert res["set"] == OK, res                # 1e300 or the bound is in range
    # a read with such inputs is finite or an error, never non-finite with OK
    assert res["get"] == ERROR or res["get_finite"], res
    if res["step"] == OK:
        assert res["finite"], res
    else:
        assert res["step"] == ERROR and res["kept"] and res["same"], res


def test_model_descriptions_declare_the_log_categories(fmu_paths):
    for model, path in fmu_paths.items():
        md = fmpy.read_model_description(str(path))
        cats = {c.name for c in md.logCategories}
        assert {"logStatusError", "logStatusWarning"} <= cats, (model, md.logCategories)
