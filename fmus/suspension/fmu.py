"""Suspension FMU: the Eq. 13 state space of the McPherson model (rolling
condition), integrated exactly for inputs held over a step.

Discretization (zero-order hold, exact for piecewise-constant inputs)::

    expm([[A, B], [0, 0]] h) = [[Ad, Bd], [0, I]],   x+ = Ad x + Bd u

Rack coupling.  The steering's intermediate shaft is by far the stiffest
link across an FMU boundary (about 3e7 N/m at the rack), so a rack force
held over a step limits the accuracy.  Within a step the rack force is
taken as::

    F(tau) = s0 + F_rack_rate tau + F_rack_accel tau^2 / 2 + k y(tau) + c v(tau)

with the steering's rack-force Jacobian ``k``, ``c`` (parameters
``rack_coupling_*``, its D matrix) acting implicitly on the suspension's own
rack motion ``y, v`` inside this exact integrator, and the column's part
``s0`` moving at the steering's held-rack rate and second rate (inputs).
``s0`` is the steering's ``F_rack_column`` (input; parameter
``rack_coupling_column_force`` true, as the shipped system binds it): a
state-only output of the steering, so the coupling stays consistent when a
master delivers the steering's outputs a step late (Jacobi: 1 ms is stable,
where the rack force evaluated at the previous step's rack position made
the shaft act on a stale rack and diverged).  Otherwise ``s0 = F_rack -
k y0 - c v0`` from the held rack force and the rack state at the step
start.  With all coupling parameters zero (defaults) this is the plain held
rack force.  Exact for that input model via one augmented matrix
exponential, cached per step size, so the result does not depend on how a
master splits its steps.

Every numeric value of the vehicle data set is a parameter
(vectors as ``key[1]``, ``key[2]``, ``key[3]``); the model is rebuilt from
them at exitInitializationMode.  This slave maps FMI variables to the
physics modules and nothing more.
"""

from __future__ import annotations

import copy

import numpy as np
from scipy.linalg import expm

from ..framework.slave import FmuInputError, TableSlave
from ..framework.variables import Var
from .mcpherson import build_suspension
from .statespace import INPUTS, OUTPUTS, state_space_matrices
from .vehicle import SCHEMA, VehicleError, default_vehicle, get, validate

#: Data-set unit -> FMI unit name.
FMI_UNIT = {"m": "m", "kg": "kg", "kg m^2": "kg.m2", "N/m": "N/m", "N m/rad": "N.m/rad",
            "-": "1", "Hz": "Hz", "N s/m": "N.s/m", "N": "N", "N/rad": "N/rad",
            "m/rev": "m/rev", "N m s/rad": "N.m.s/rad"}


# Read once at import: an importer may delete the folder it extracted the
# FMU to while the module stays cached in the process.
_DEFAULT_VEHICLE = default_vehicle()


def _parameter_vars():
    default = _DEFAULT_VEHICLE
    out = []
    for key, f in SCHEMA.items():
        # Steering and unbalance data belong to other FMUs.
        if f.kind == "str" or key.startswith(("steering.", "unbalance.")):
            continue
        desc = f"{f.doc or key} [{f.unit}] ({f.source})" if f.source else key
        common = dict(causality="parameter", unit=FMI_UNIT[f.unit], min=f.lo, max=f.hi,
                      exclusive_min=f.positive)
        if f.kind == "vec3":
            for i, x in enumerate(get(default, key)):
                out.append(Var(f"{key}[{i + 1}]", description=f"{desc}, component {i + 1}",
                               start=float(x), **common))
        else:
            out.append(Var(key, description=desc, start=float(get(default, key)), **common))
    return tuple(out)


#: Inputs a master should sample at the step start, not mid-step: the rack
#: coupling extrapolates the rack force over the step itself from its value
#: and rates there (sampled mid-step, with the other inputs, the shipped
#: system diverges at 1 ms; ``benchmarks/accuracy_table.py``).
EVALUATION_POINTS = {"F_rack": 0.0, "F_rack_rate": 0.0, "F_rack_accel": 0.0,
                     "F_rack_column": 0.0}

#: Rack coupling (see the module docstring): the rack force's rate with the
#: rack held and the connected steering's rack-force Jacobian.
COUPLING = (
    Var("F_rack_rate", "input", "N/s",
        "Rate of the rack force with the rack held (the steering's F_rack_rate); the rack "
        "force within a step is F_rack + F_rack_rate tau + k (y - y0) + c (v - v0)",
        evaluation_point=EVALUATION_POINTS["F_rack_rate"]),
    Var("F_rack_accel", "input", "N/s2",
        "Second rate of the rack force with the rack held (the steering's F_rack_accel): "
        "adds F_rack_accel tau^2 / 2 within a step",
        evaluation_point=EVALUATION_POINTS["F_rack_accel"]),
    Var("F_rack_column", "input", "N",
        "Column's part of the rack force (the steering's F_rack_column, state only): with "
        "rack_coupling_column_force the rack force within a step is F_rack_column + "
        "F_rack_rate tau + F_rack_accel tau^2 / 2 + k y + c v (F_rack then enters the tie-rod "
        "force outputs only)",
        evaluation_point=EVALUATION_POINTS["F_rack_column"]),
    Var("rack_coupling_column_force", "parameter", "1",
        "true: the rack coupling takes the column's force from F_rack_column and adds k y + "
        "c v with the suspension's own rack motion (consistent when the steering's outputs "
        "arrive a step late, as in Jacobi); false: from F_rack - k y0 - c v0",
        start=False, kind="Boolean"),
    Var("rack_coupling_stiffness", "parameter", "N/m",
        "k = dF_rack/d rack_y of the connected steering (<= 0; 0: none)", start=0.0, max=0.0),
    Var("rack_coupling_damping", "parameter", "N.s/m",
        "c = dF_rack/d rack_vy of the connected steering (<= 0; 0: none)", start=0.0, max=0.0),
)

VARIABLES = (
    tuple(Var(n, "input", u, d, evaluation_point=EVALUATION_POINTS.get(n))
          for n, u, d in INPUTS)
    + tuple(Var(n, "output", u, d) for n, u, d in OUTPUTS)
    + _parameter_vars()
    + COUPLING
)


class Suspension(TableSlave):
    """McPherson front suspension, Eq. 13 state space (rolling condition)."""

    VARIABLES = VARIABLES
    DESCRIPTION = ("McPherson front suspension (48-coordinate linear elasto-kinematic model, "
                   "Eq. 13 state space, rolling condition) of shimmy-cosim")
    state_arrays = ("x",)

    def setup(self, params):
        vehicle = copy.deepcopy(_DEFAULT_VEHICLE)
        for key, f in SCHEMA.items():
            if f"{key}[1]" not in params and key not in params:
                continue  # not a parameter of this FMU: shipped default
            if f.kind == "vec3":
                node = get(vehicle, key.rsplit(".", 1)[0])
                node[key.rsplit(".", 1)[1]] = [params[f"{key}[{i}]"] for i in (1, 2, 3)]
            elif f.kind == "float":
                node = get(vehicle, key.rsplit(".", 1)[0])
                node[key.rsplit(".", 1)[1]] = params[key]
        try:
            validate(vehicle, where="Suspension parameters")
            sus = build_suspension(vehicle, "rolling")
        except VehicleError as exc:
            raise FmuInputError(str(exc)) from None
        self.ss = state_space_matrices(sus)
        self.x = np.zeros(self.ss.A.shape[0])
        self.u = np.zeros(len(self.ss.inputs))
        self._disc = {}
        self._k = params["rack_coupling_stiffness"]
        self._c = params["rack_coupling_damping"]
        self._column = bool(params["rack_coupling_column_force"])
        if self._column and self._k == 0.0 and self._c == 0.0:
            raise FmuInputError(
                "rack_coupling_column_force = true needs the connected steering's rack-force "
                "Jacobian rack_coupling_stiffness / rack_coupling_damping (both are 0): the "
                "rack force would lose its rack-position part")
        self._ir = self.ss.inputs.index("F_rack")
        self._cy = self.ss.C[self.ss.outputs.index("rack_y")]
        self._cv = self.ss.C[self.ss.outputs.index("rack_vy")]

    def _discrete(self, h):
        """Exact step matrices for ``z = [x, s, r, a]``: rack force ``F = s
        + k (y - y0) + c (v - v0)``, ``s' = r``, ``r' = a`` (held-rack rate
        and second rate), other inputs held:
        ``x+ = Ad x + Bs s0 + Br r + Ba a + Bd u``."""
        d = self._disc.get(h)
        if d is None:
            A, B = self.ss.A, self.ss.B
            n, m = B.shape
            br = B[:, self._ir]
            E = np.zeros((n + 3 + m, n + 3 + m))
            E[:n, :n] = A + np.outer(br, self._k * self._cy + self._c * self._cv)
            E[:n, n] = br
            E[n, n + 1] = 1.0
            E[n + 1, n + 2] = 1.0
            E[:n, n + 3:] = B
            E[:n, n + 3 + self._ir] = 0.0  # the rack force enters through s
            F = expm(E * h)
            d = self._disc[h] = (F[:n, :n].copy(), F[:n, n].copy(), F[:n, n + 1].copy(),
                                 F[:n, n + 2].copy(), F[:n, n + 3:].copy())
        return d

    def _read_inputs(self):
        for i, name in enumerate(self.ss.inputs):
            self.u[i] = self.values[name]

    def compute_outputs(self):
        self._read_inputs()
        y = self.ss.C @ self.x + self.ss.D @ self.u
        for name, val in zip(self.outputs, y):
            self.values[name] = float(val)

    def advance(self, t, h):
        Ad, Bs, Br, Ba, Bd = self._discrete(h)
        self._read_inputs()
        x = self.x
        if self._column:
            s0 = self.values["F_rack_column"]
        else:
            s0 = self.u[self._ir] - self._k * (self._cy @ x) - self._c * (self._cv @ x)
        self.x = (Ad @ x + Bs * s0 + Br * self.values["F_rack_rate"]
                  + Ba * self.values["F_rack_accel"] + Bd @ self.u)

    def output_dependencies(self):
        ft = self.ss.feedthrough
        return {o: [self.ss.inputs[j] for j in np.flatnonzero(ft[i])]
                for i, o in enumerate(self.outputs)}

    # Tie-rod forces have direct feedthrough of the wheel forces.
    FEEDTHROUGH = True
    _column = False  # rack_coupling_column_force, set at initialization
