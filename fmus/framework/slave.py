"""Base class of every shimmy FMU slave (pythonfmu ``Fmi2Slave``).

A subclass declares ``VARIABLES`` (a tuple of :class:`Var`) and implements

* ``setup(params)``: build the physics from the parameter values (called at
  exitInitializationMode, so parameters set by the importer are used);
* ``compute_outputs()``: outputs from state and current inputs (called after
  initialization, after every doStep and, for ``FEEDTHROUGH = True``, before
  the first read of a variable after an input was set: outputs are always
  consistent with the current inputs when they are read, as FMI 2.0 requires
  for direct feedthrough, but a host that sets inputs several times before
  reading, or sets them right before ``doStep``, pays for one evaluation);
* ``advance(t, h)``: integrate the state over ``[t, t + h]`` (reads inputs,
  parameters and its own state only, never outputs: they may be stale when
  it runs);
* ``state_arrays`` (names of internal numpy/float attributes saved with the
  FMU state) and optionally ``output_dependencies()``.

Values live in ``self.values`` (name -> value); the physics reads them by
name.  A bad value (NaN, out of range, unknown choice) or a failure in the
physics makes the FMI call return fmi2Error with a log message naming the
variable, its value and the allowed range; the host never sees a crash.

Performance: ``get_real`` and ``set_real`` are overridden with a fast path
(value reference -> name tables built once; one dict operation and one
range comparison per value) in front of pythonfmu's per-variable
getter/setter lambdas, which remain the path for anything unusual (a bad
value, a parameter, an unknown reference), so errors and their messages are
unchanged.  What remains per FMI call is pythonfmu's C++/Python boundary
(a few microseconds; see ``benchmarks/run.py``).

Shipped inside every FMU: imports the standard library, numpy and pythonfmu.
"""

from __future__ import annotations

import json
import math
import os
import sys

import numpy as np
from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

from .variables import FmuInputError, check_table

__all__ = ["TableSlave", "FmuInputError"]

_KIND = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}

#: pythonfmu 0.7 (PySlaveInstance::handle_py_exception -> cleanPyObject)
#: releases its references to the slave class, the slave instance and its
#: log queue on every Python exception that reaches it, without owning new
#: ones and without forgetting the pointers.  The instance is then used (and
#: finally released again by fmi2FreeInstance) through dangling references:
#: a second error followed by fmi2Terminate segfaults the host.  Holding one
#: extra reference to each per exception keeps the three objects alive.
_PYTHONFMU_KEEPALIVE = []


_CHANNELS = {}


def _loader_function(slave, name, restype, argtypes):
    """Function ``name`` of the FMU's native loader (see
    ``native/loader.c``), or None when the FMU runs without it."""
    res = getattr(slave, "resources", None)
    if not res:
        return None
    key = (res, name)
    if key not in _CHANNELS:
        import ctypes
        import platform
        func = None
        if platform.system() == "Linux":
            lib = os.path.join(os.path.dirname(os.path.abspath(res)), "binaries", "linux64",
                               f"{type(slave).__name__}.so")
            try:
                func = getattr(ctypes.CDLL(lib), name)
                func.restype = restype
                func.argtypes = argtypes
            except (OSError, AttributeError):
                func = None
        _CHANNELS[key] = func
    return _CHANNELS[key]


def _error_channel(slave):
    """``shimmy_fmu_report_error`` of the native loader, or None."""
    return _loader_function(slave, "shimmy_fmu_report_error", None, [])


def _derivative_channel(slave):
    """``shimmy_fmu_input_derivative`` of the native loader, or None."""
    import ctypes
    return _loader_function(slave, "shimmy_fmu_input_derivative", ctypes.c_int,
                            [ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_double)])


def _start_overrides(cls):
    """Parameter start values shipped with the FMU (``start_values.json`` at
    the root of its unique package, written by ``shimmy build-fmus
    --vehicle``); empty when running from the source tree."""
    module = sys.modules.get(cls.__module__)
    if module is None or not getattr(module, "__file__", None):
        return {}
    pkg_root = os.path.dirname(os.path.dirname(os.path.abspath(module.__file__)))
    path = os.path.join(pkg_root, "start_values.json")
    if not os.path.exists(path):
        return {}
    with open(path) as fh:
        data = json.load(fh)
    table = {v.name: v for v in cls.VARIABLES}
    return {k: table[k].check(v) for k, v in data.items() if k in table}


class TableSlave(Fmi2Slave):
    """pythonfmu slave driven by a declarative variable table."""

    VARIABLES: tuple = ()
    FEEDTHROUGH = False
    DESCRIPTION = ""
    author = "shimmy-cosim developers"
    license = "MIT"
    version = "0.1.0"
    state_arrays: tuple = ()
    #: True: the FMU declares ``canInterpolateInputs`` and its ``advance``
    #: reads the master's input derivatives with :meth:`input_derivative`.
    INTERPOLATE_INPUTS = False

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.description = self.DESCRIPTION
        check_table(self.VARIABLES)
        self.table = {v.name: v for v in self.VARIABLES}
        self.values = {v.name: v.start for v in self.VARIABLES}
        self.values.update(_start_overrides(type(self)))
        self.inputs = [v.name for v in self.VARIABLES if v.causality == "input"]
        self.outputs = [v.name for v in self.VARIABLES if v.causality == "output"]
        self.parameters = [v.name for v in self.VARIABLES if v.causality == "parameter"]
        self.initialized = False
        self.failed = None
        self._setup_params = None
        self._der_read = None
        for v in self.VARIABLES:
            self.register_variable(_KIND[v.kind](
                v.name, causality=getattr(Fmi2Causality, v.causality),
                variability=getattr(Fmi2Variability, v.fmi_variability),
                description=v.description,
                start=v.start if v.causality in ("parameter", "input") else None,
                getter=(lambda n=v.name: self.values[n]),
                setter=(lambda x, n=v.name: self._set(n, x))), nested=False)
        self._stale = False  # FEEDTHROUGH: inputs set since outputs were computed
        # Fast-path tables (value reference -> name; Real inputs -> checked
        # range).  A value outside [lo, hi] (NaN and +-inf included: the
        # bounds are finite) leaves the fast path for the checked setter.
        self._real_names = {}
        self._real_inputs = {}
        for vr, sv in self.vars.items():
            var = self.table.get(sv.name)
            if var is None or var.kind != "Real":
                continue
            self._real_names[vr] = var.name
            if var.causality == "input":
                lo = math.nextafter(var.min, math.inf) if var.exclusive_min else var.min
                self._real_inputs[vr] = (var.name, max(lo, -sys.float_info.max),
                                         min(var.max, sys.float_info.max))
            if isinstance(self.values[var.name], int) and not isinstance(
                    self.values[var.name], bool):
                self.values[var.name] = float(self.values[var.name])

    # ---------------------------------------------------------- helpers
    def _set(self, name, value):
        var = self.table[name]
        if var.causality == "output":
            raise FmuInputError(f"{name} is an output and cannot be set")
        if self.initialized and var.causality == "parameter" and var.fmi_variability == "fixed":
            raise FmuInputError(f"{name} is a fixed parameter: set it before "
                                "exitInitializationMode (or after fmi2Reset)")
        self.values[name] = var.check(value)

    def p(self, name):
        """Value of a variable by name."""
        return self.values[name]

    def input_derivative(self, name, order):
        """Time derivative of order ``order`` (>= 1) of Real input ``name``
        at the step start, as the master set it for the running step with
        ``fmi2SetRealInputDerivatives``; 0.0 when it set none (or the FMU
        runs without the native loader, which implements that call).  Call
        it from :meth:`advance` only: the loader forgets the derivatives
        when the step ends."""
        if self._der_read is None:
            import ctypes
            func = _derivative_channel(self)
            buf = ctypes.c_double(0.0)
            ref = ctypes.byref(buf)
            vrs = {sv.name: vr for vr, sv in self.vars.items()}
            if func is None:
                self._der_read = lambda n, k: 0.0
            else:
                def read(n, k):
                    return buf.value if func(vrs[n], k, ref) else 0.0
                self._der_read = read
        return self._der_read(name, order)

    def fail(self, message):
        """Log ``message`` as an error; the FMI call then returns fmi2Error."""
        self.log(message, Fmi2Status.error)
        self.failed = message
        raise FmuInputError(message)

    def _guard(self, func, *args):
        try:
            return func(*args)
        except Exception as exc:  # noqa: BLE001 - every failure -> fmi2Error, logged
            self._failure(exc)
            return None

    def _failure(self, exc):
        """Log ``exc`` and make the current FMI call return fmi2Error (the
        native loader's channel); without the loader, re-raise it."""
        msg = str(exc) if isinstance(exc, FmuInputError) else f"{type(exc).__name__}: {exc}"
        if self.failed != str(exc):
            self.log(f"{self.instance_name}: {msg}", Fmi2Status.error)
        report = _error_channel(self)
        if report is not None:
            # The native loader returns fmi2Error for this call; the
            # instance stays usable (reset, terminate, free).
            report()
            return
        # No loader (plain pythonfmu binary): the exception becomes
        # fmi2Fatal, after which pythonfmu has dropped its references.
        _PYTHONFMU_KEEPALIVE.append((self, type(self), self._get_log_queue()))
        raise exc

    def _refresh(self):
        """Outputs from the current inputs (FEEDTHROUGH, after a set)."""
        self._stale = False
        self._guard(self.compute_outputs)

    # ------------------------------------------------ FMI entry points
    def set_real(self, vrs, values):
        spec, vals = self._real_inputs, self.values
        try:
            for vr, x in zip(vrs, values):
                name, lo, hi = spec[vr]
                if lo <= x <= hi:
                    vals[name] = float(x)
                else:
                    break
            else:
                if self.FEEDTHROUGH and self.initialized:
                    self._stale = True
                return
        except (KeyError, TypeError):
            pass
        # Not a plain in-range Real input: the checked path (it sets the
        # values in order again and reports the first bad one).
        self._guard(super().set_real, vrs, values)
        if self.FEEDTHROUGH and self.initialized:
            self._stale = True

    def get_real(self, vrs):
        if self._stale:
            self._refresh()
        vals, names = self.values, self._real_names
        try:
            return [vals[names[vr]] for vr in vrs]
        except KeyError:
            return super().get_real(vrs)  # raises for a non-Real reference

    def get_integer(self, vrs):
        if self._stale:
            self._refresh()
        return super().get_integer(vrs)

    def get_boolean(self, vrs):
        if self._stale:
            self._refresh()
        return super().get_boolean(vrs)

    def get_string(self, vrs):
        if self._stale:
            self._refresh()
        return super().get_string(vrs)

    def set_integer(self, vrs, values):
        self._guard(super().set_integer, vrs, values)
        if self.FEEDTHROUGH and self.initialized:
            self._stale = True

    def set_string(self, vrs, values):
        self._guard(super().set_string, vrs, values)
        if self.FEEDTHROUGH and self.initialized:
            self._stale = True

    def set_boolean(self, vrs, values):
        self._guard(super().set_boolean, vrs, values)
        if self.FEEDTHROUGH and self.initialized:
            self._stale = True

    def exit_initialization_mode(self):
        def init():
            for v in self.VARIABLES:  # start values may also be out of range
                if v.causality != "output":
                    self.values[v.name] = v.check(self.values[v.name])
            self._do_setup({n: self.values[n] for n in self.parameters})
            self.initialized = True
            self._stale = False
            self.compute_outputs()
        self._guard(init)

    def do_step(self, current_time, step_size):
        try:
            if not self.initialized:
                raise FmuInputError("doStep called before exitInitializationMode")
            if not (step_size > 0.0 and step_size < math.inf):  # also rejects NaN
                raise FmuInputError(f"step size {step_size!r} must be > 0")
            self.advance(current_time, step_size)
            # the outputs after the step, from the inputs held over it
            self._stale = False
            self.compute_outputs()
            vals = self.values
            if not math.isfinite(sum(map(vals.__getitem__, self.outputs))):
                for name in self.outputs:  # find it (a finite sum can overflow)
                    if not math.isfinite(vals[name]):
                        raise FmuInputError(
                            f"output {name} became {vals[name]!r} at t = "
                            f"{current_time + step_size!r} s (unstable or invalid inputs)")
        except Exception as exc:  # noqa: BLE001 - every failure -> fmi2Error, logged
            self._failure(exc)
        return True

    # --------------------------------------------------------- state
    def _get_fmu_state(self):
        if self._stale:
            self._refresh()
        state = {"values": dict(self.values), "initialized": self.initialized}
        arrays = {}
        for name in self.state_arrays:
            x = getattr(self, name)
            arrays[name] = x.tolist() if isinstance(x, np.ndarray) else x
        state["arrays"] = arrays
        return state

    def _set_fmu_state(self, state):
        self.values = dict(state["values"])
        params = {n: self.values[n] for n in self.parameters}
        if state["initialized"] and params != self._setup_params:
            # The state was taken with other parameters (or before this
            # instance was initialized): rebuild the physics first.
            self._do_setup(params)
        for name, x in state["arrays"].items():
            old = getattr(self, name, None)
            setattr(self, name, np.array(x, dtype=float) if isinstance(old, np.ndarray) else x)
        self.initialized = state["initialized"]
        self._stale = False  # the saved outputs were consistent with the saved inputs

    def _do_setup(self, params):
        self.setup(params)
        self._setup_params = dict(params)

    # ------------------------------------------------ to implement
    def setup(self, params):  # pragma: no cover - abstract
        raise NotImplementedError

    def compute_outputs(self):  # pragma: no cover - abstract
        raise NotImplementedError

    def advance(self, t, h):  # pragma: no cover - abstract
        raise NotImplementedError

    def output_dependencies(self):
        """Output name -> list of input names it depends on directly
        (FMI ModelStructure/Outputs).  Default: no direct feedthrough."""
        return {name: [] for name in self.outputs}
