"""From a :class:`~orchestrator.cosim.system.System` and its FMUs' model
descriptions to a run plan, without instantiating any FMU.

Two callers share these checks and rules: the :class:`~orchestrator.cosim.
master.Master` (which raises :class:`MasterError` on the first problem) and
:func:`orchestrator.cosim.ssp.validate_system` / ``shimmy validate`` (which
lists them all).  The rules, FMI 2.0 (sections 2.2.7 and 4.2):

- a *parameter binding* sets a variable of causality ``parameter`` or
  ``input`` that is not ``constant``, with a value of the variable's type
  (an Integer value for a Real variable, and an Integer for an
  Enumeration, are exact);
- a *connection* goes from an ``output`` to an ``input`` that is not
  ``constant`` or ``fixed``, of the same type, each input driven once;
- an input that is neither connected, bound nor has a start value cannot
  be run.

The plan (:func:`build_plan`) adds what the master needs to step the system:

- the feedthrough graph: connection ``A.y -> B.u`` is *direct* when a
  connected output of ``B`` depends directly on ``u``
  (``ModelStructure/Outputs``, no ``dependencies`` attribute meaning all);
  the Gauss-Seidel order is the topological order on the direct edges
  (ties in system order, :func:`gauss_seidel_order`); a cycle of direct
  edges, a self-loop ``A.y -> A.u`` included, is an algebraic loop;
- the evaluation point ``theta`` of every input (fraction of the step);
- the recording plan: the recorded columns, the recording stride and the
  FMUs whose direct outputs are re-read at a recording point to be
  consistent with the inputs at that time (see the master's "Recording and
  failures").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from orchestrator.cosim.model_description import ModelDescription, Variable
from orchestrator.cosim.system import Component, System

__all__ = ["MasterError", "UnitPlan", "Plan", "build_plan", "binding_problems",
           "connection_problems", "unset_input_problems", "gauss_seidel_order",
           "held_input_points", "python_type", "ALGORITHMS", "EXTRAPOLATIONS", "DEGREE",
           "DEFAULT_EVALUATION_POINT"]

ALGORITHMS = ("jacobi", "gauss-seidel")
EXTRAPOLATIONS = ("none", "linear", "quadratic")
DEGREE = {"none": 0, "linear": 1, "quadratic": 2}

#: Evaluation point (fraction of the step) of the held inputs of an FMU.
DEFAULT_EVALUATION_POINT = 0.5


class MasterError(ValueError):
    """The system or the run options cannot be run (a configuration error,
    raised before any FMU is stepped)."""


# ------------------------------------------------------------- shared checks
def python_type(value) -> str:
    """The FMI type name of a Python (or numpy scalar) value."""
    if isinstance(value, bool):
        return "Boolean"
    if isinstance(value, int):
        return "Integer"
    if isinstance(value, float):
        return "Real"
    if isinstance(value, str):
        return "String"
    if hasattr(value, "dtype"):  # numpy scalar
        return python_type(value.item())
    return type(value).__name__


def binding_problems(comp: Component, md: ModelDescription, binding_types: dict | None = None,
                     values: bool = True) -> list[str]:
    """Problems of the parameter bindings of ``comp`` against ``md``.

    ``binding_types``: (component, name) -> type declared in an SSD file.
    ``values``: also check Real/Integer values against min/max and Real
    values for finiteness (the master leaves that to the FMU, which checks
    its own values at initialization and says why in its log)."""
    problems = []
    fmu = Path(comp.source).name
    for pname, value in comp.parameters.items():
        at = f"parameter binding {comp.name}.{pname}"
        v = md.variables.get(pname)
        if v is None:
            problems.append(f"{at}: unknown variable (not a parameter or input of {fmu})")
            continue
        if v.causality not in ("parameter", "input"):
            problems.append(f"{at}: causality mismatch: the variable is {v.causality!r}; "
                            f"a binding needs a parameter (or an input)")
        elif v.variability == "constant":
            problems.append(f"{at}: the variable is constant and cannot be set")
        declared = (binding_types or {}).get((comp.name, pname))
        btype = declared or python_type(value)
        ok = btype == v.type or (declared is None and btype == "Integer" and v.type == "Real") \
            or (v.type == "Enumeration" and btype == "Integer")
        if not ok:
            problems.append(f"{at}: type mismatch: {btype} value for {v.type} variable")
        elif values and v.type in ("Real", "Integer") and not isinstance(value, bool):
            x = float(value)
            if not math.isfinite(x) and v.type == "Real":
                problems.append(f"{at}: value {x} is not finite")
            elif (v.min is not None and x < v.min) or (v.max is not None and x > v.max):
                problems.append(f"{at}: value {value} is outside [{v.min}, {v.max}]")
    return problems


def _end_problems(at: str, role: str, elem: str, var: str, v: Variable) -> list[str]:
    if role == "start":
        if v.causality != "output":
            return [f"{at}: causality mismatch: start {elem}.{var} is {v.causality!r}; it "
                    f"must be an output"]
        return []
    if v.causality != "input":
        return [f"{at}: causality mismatch: end {elem}.{var} is {v.causality!r}; it must be "
                f"an input"]
    if v.variability in ("constant", "fixed"):
        return [f"{at}: end {elem}.{var} is {v.variability} and cannot be driven"]
    return []


def connection_problems(system: System, mds: dict, connectors: dict | None = None
                        ) -> tuple[list[str], dict]:
    """Problems of the connections of ``system``, and the driver of each
    connected input ((end, end_var) -> (start, start_var)).

    ``mds``: component name -> :class:`ModelDescription`, or None for one
    whose FMU is missing (already reported: its ends are skipped).
    ``connectors``: (element, name) -> (kind, type) declared in an SSD file
    (each end must be declared)."""
    problems, seen, driver = [], set(), {}
    for con in system.connections:
        at = f"connection {con}"
        if con in seen:
            problems.append(f"{at}: duplicate connection")
            continue
        seen.add(con)
        end = (con.end, con.end_var)
        if end in driver:
            problems.append(f"{at}: input {con.end}.{con.end_var} is already connected to "
                            f"{driver[end][0]}.{driver[end][1]}")
        else:
            driver[end] = (con.start, con.start_var)
        ends = []
        for role, elem, var in (("start", con.start, con.start_var),
                                ("end", con.end, con.end_var)):
            if elem not in mds:
                problems.append(f"{at}: unknown element {elem!r} (unknown component name)")
                ends.append(None)
                continue
            md = mds[elem]
            v = None if md is None else md.variables.get(var)
            if md is not None and v is None:
                problems.append(f"{at}: unknown variable {elem}.{var} (not in "
                                f"{Path(system.component(elem).source).name})")
            if v is None:
                ends.append(None)
                continue
            if connectors is not None and (elem, var) not in connectors:
                problems.append(f"{at}: {elem}.{var} is not declared in the element's "
                                f"ssd:Connectors")
            problems += _end_problems(at, role, elem, var, v)
            ends.append(v)
        if ends[0] is not None and ends[1] is not None and ends[0].type != ends[1].type:
            problems.append(f"{at}: type mismatch: {ends[0].type} {con.start}.{con.start_var}"
                            f" -> {ends[1].type} {con.end}.{con.end_var}")
    return problems, driver


def unset_input_problems(system: System, mds: dict, driver: dict) -> list[str]:
    """Inputs that are neither connected, bound nor have a start value."""
    problems = []
    for c in system.components:
        md = mds.get(c.name)
        for v in ([] if md is None else md.variables.values()):
            if v.causality == "input" and v.start is None and (c.name, v.name) not in driver \
                    and v.name not in c.parameters:
                problems.append(f"input {c.name}.{v.name}: not connected and has no start "
                                f"value")
    return problems


def gauss_seidel_order(names: list, edges: list) -> tuple[list, list]:
    """Topological order of ``names`` on the direct edges ``(a, b)``
    (``a`` before ``b``), ties in the given order.  Returns ``(order,
    loops)``: members of cycles are appended in the given order; they and
    the FMUs with a self-loop ``(a, a)`` (which keep their place: nothing
    else has to come first) are listed in ``loops``, in the given order."""
    preds = {n: set() for n in names}
    selfloops = {a for a, b in edges if a == b}
    for a, b in edges:
        if a != b:
            preds[b].add(a)
    order, placed = [], set()
    while len(order) < len(names):
        for n in names:
            if n not in placed and preds[n] <= placed:
                order.append(n)
                placed.add(n)
                break
        else:
            break
    cycles = [n for n in names if n not in placed]
    loops = [n for n in names if n not in placed or n in selfloops]
    return order + cycles, loops


def held_input_points(md: ModelDescription) -> dict:
    """Input name -> evaluation point from the ``shimmy-cosim`` ``HeldInput``
    annotations of ``md``.  Raises :class:`MasterError` naming the FMU,
    variable and value for one that is not a number in [0, 1] or not on a
    Real input."""
    points = {}
    for name, text in md.held_inputs().items():
        try:
            theta = float(text)
        except (TypeError, ValueError):
            theta = math.nan
        v = md.variables[name]
        if not 0.0 <= theta <= 1.0 or v.causality != "input" or v.type != "Real":
            raise MasterError(f"{md.model_name}: annotation HeldInput evaluationPoint="
                              f"{text!r} on {name!r}: allowed a number in 0..1 on a Real input")
        points[name] = theta
    return points


# ----------------------------------------------------------------- the plan
@dataclass
class UnitPlan:
    """Static plan of one FMU instance (nothing here changes during a run).

    Attributes
    ----------
    name : str
    comp : Component
    md : ModelDescription
    ratio : int
        Steps once every ``ratio`` base steps.
    held_points : dict
        Input -> evaluation point from the FMU's annotations.
    in_names : list of str
        Connected inputs, in connection order.
    in_src : list of (str, str)
        Source (instance, output) of each connected input.
    out_names : list of str
        Gathered outputs: connected ones, then recorded ones.
    col0 : int
        First column of its outputs in the exchange arrays.
    src_cols : ndarray of intp
        Exchange column of the source of each input.
    theta : list of float
        Evaluation point of each input [fraction of the step].
    interp : bool
        Gets its inputs at the step start with their derivatives.
    dft : bool
        A connected output depends directly on a connected input.
    post_set : bool
        Gauss-Seidel: its inputs are set again after its doStep.
    skip_pre : bool
        The set before doStep is the post-step set it already had.
    groups : list of (str, float, ndarray, ndarray)
        Inputs grouped by (source instance, evaluation point): the rows in
        its inputs and the source columns.
    rf_names : list of str or None
        Outputs re-read at a recording point (None: none).
    """

    name: str
    comp: Component
    md: ModelDescription
    ratio: int
    held_points: dict
    in_names: list = field(default_factory=list)
    in_src: list = field(default_factory=list)
    out_names: list = field(default_factory=list)
    col0: int = 0
    src_cols: np.ndarray = None
    theta: list = field(default_factory=list)
    interp: bool = False
    dft: bool = False
    post_set: bool = False
    skip_pre: bool = False
    groups: list = field(default_factory=list)
    rf_names: list | None = None

    @property
    def n_in(self) -> int:
        return len(self.in_names)

    @property
    def n_out(self) -> int:
        return len(self.out_names)


@dataclass
class Plan:
    """Everything the master decides before instantiating an FMU.

    Attributes
    ----------
    system : System
    h, t0, t_end : float
        Base step, start and stop time [s].
    n_steps : int
    algorithm, extrapolation : str
    degree : int
        Degree of the extrapolation polynomial.
    lcm : int
        Least common multiple of the step ratios.
    units : list of UnitPlan
        In system order.
    order : list of str
        Stepping order (system order for Jacobi).
    loops : list of str
        Members of algebraic loops (self-loops included).
    columns : list of str
        Recorded ``instance.variable``.
    rec_cols : ndarray of intp
        Exchange column of each recorded output.
    n_cols, n_inputs : int
        Gathered outputs and connected inputs of all FMUs.
    refresh : list of str
        FMUs re-read at a recording point, in that order.
    stride : int
        Base steps per recorded row.
    output_interval : float
        [s]
    """

    system: System
    h: float
    t0: float
    t_end: float
    n_steps: int
    algorithm: str
    extrapolation: str
    degree: int
    lcm: int
    units: list
    order: list = field(default_factory=list)
    loops: list = field(default_factory=list)
    columns: list = field(default_factory=list)
    rec_cols: np.ndarray = None
    n_cols: int = 0
    n_inputs: int = 0
    refresh: list = field(default_factory=list)
    stride: int = 1
    output_interval: float = 0.0

    def unit(self, name: str) -> UnitPlan:
        return next(u for u in self.units if u.name == name)


def _raise_first(problems):
    if problems:
        raise MasterError(problems[0])


def _timing(system, step, start_time, stop_time, algorithm, extrapolation):
    """(h, t0, t_end, n_steps) of the run options; raises MasterError."""
    exp = system.experiment
    h = float(exp.step if step is None else step)
    t0 = float(exp.start if start_time is None else start_time)
    t_end = float(exp.stop if stop_time is None else stop_time)
    if not (math.isfinite(h) and h > 0):
        raise MasterError(f"step = {h!r} s: allowed > 0")
    if not (math.isfinite(t0) and math.isfinite(t_end)):
        raise MasterError(f"start/stop time {t0!r}/{t_end!r} s: allowed finite")
    if algorithm not in ALGORITHMS:
        raise MasterError(f"algorithm = {algorithm!r}: allowed {', '.join(ALGORITHMS)}")
    if extrapolation not in EXTRAPOLATIONS:
        raise MasterError(f"extrapolation = {extrapolation!r}: allowed "
                          f"{', '.join(EXTRAPOLATIONS)}")
    n = (t_end - t0) / h
    n_steps = int(round(n))
    if n_steps < 1 or abs(n - n_steps) > 1e-6 * max(1.0, n):
        raise MasterError(f"stop_time - start_time = {t_end - t0!r} s must be a "
                          f"positive multiple of the step {h!r} s")
    return h, t0, t0 + n_steps * h, n_steps


def _units(system, mds):
    """UnitPlans with their bindings checked; raises MasterError."""
    units = []
    for comp in system.components:
        md = mds[comp.name]
        if not (isinstance(comp.step_ratio, (int, np.integer)) and comp.step_ratio >= 1):
            raise MasterError(f"component {comp.name!r}: step_ratio = "
                              f"{comp.step_ratio!r}: allowed integer >= 1")
        _raise_first(binding_problems(comp, md, values=False))
        units.append(UnitPlan(comp.name, comp, md, int(comp.step_ratio), held_input_points(md)))
    return units


def _connect(system, mds, by_name, outputs):
    """Check the connections; fill in_names, in_src and out_names; returns
    the recorded columns."""
    problems, driver = connection_problems(system, mds)
    _raise_first(problems)
    for con in system.connections:
        for inst, var in ((con.start, con.start_var), (con.end, con.end_var)):
            v = mds[inst].variables[var]
            if v.type != "Real":
                raise MasterError(f"connection {con}: {inst}.{var} is {v.type}; the "
                                  "master couples Real variables only")
    _raise_first(unset_input_problems(system, mds, driver))
    for con in system.connections:
        by_name[con.end].in_names.append(con.end_var)
        by_name[con.end].in_src.append((con.start, con.start_var))
    if outputs is None:
        record = [f"{u.name}.{v.name}" for u in by_name.values()
                  for v in u.md.variables.values()
                  if v.causality == "output" and v.type == "Real"]
    else:
        record = list(outputs)
    for con in system.connections:
        if con.start_var not in by_name[con.start].out_names:
            by_name[con.start].out_names.append(con.start_var)
    for full in record:
        inst, _, var = full.partition(".")
        u = by_name.get(inst)
        v = u.md.variables.get(var) if u else None
        if v is None or v.type != "Real":
            raise MasterError(f"output {full!r}: no Real variable {var!r} in component "
                              f"{inst!r}")
        if var not in u.out_names:
            u.out_names.append(var)
    return record


def _evaluation_point(spec, u, name):
    """Evaluation point of input ``name`` of ``u``: ``instance.variable``,
    then the instance, then the FMU's HeldInput annotation, then the
    default."""
    model = u.held_points.get(name, DEFAULT_EVALUATION_POINT)
    if spec is None:
        return model
    if isinstance(spec, dict):
        for key in (f"{u.name}.{name}", u.name):
            if key in spec:
                return spec[key]
        return model
    return spec


def _inputs_plan(u, degree, evaluation_point, input_derivatives):
    """theta, interp and groups of ``u``; raises MasterError."""
    u.interp = bool(input_derivatives and degree >= 1 and u.n_in
                    and u.md.can_interpolate_inputs)
    u.theta = []
    for name in u.in_names:
        if u.interp:
            if isinstance(evaluation_point, dict) and any(
                    k in evaluation_point for k in (f"{u.name}.{name}", u.name)):
                raise MasterError(
                    f"evaluation point of {u.name}.{name}: {u.md.model_name} "
                    "interpolates its inputs (canInterpolateInputs); they are set at "
                    "the step start with their derivatives (input_derivatives=False "
                    "to hold them instead)")
            u.theta.append(0.0)
            continue
        theta = _evaluation_point(evaluation_point, u, name)
        if not (isinstance(theta, (int, float)) and 0.0 <= theta <= 1.0):
            raise MasterError(f"evaluation point of {u.name}.{name} = {theta!r}: "
                              "allowed 0..1")
        u.theta.append(float(theta))
    groups = {}
    for i, (s, _) in enumerate(u.in_src):
        groups.setdefault((s, u.theta[i]), []).append(i)
    u.groups = [(s, th, np.array(rows, dtype=np.intp),
                 u.src_cols[np.array(rows, dtype=np.intp)])
                for (s, th), rows in groups.items()]


def _dependencies(u):
    """Output -> names of its direct dependencies (None: all)."""
    return {o: (None if d is None else set(d)) for o, d in u.md.dependencies.items()}


def _feedthrough(plan, by_name, deps, order_override):
    """dft of every unit, the stepping order, algebraic loops, post_set and
    skip_pre; raises MasterError for a bad order override."""
    connected_out = {u.name: set() for u in plan.units}
    for con in plan.system.connections:
        connected_out[con.start].add(con.start_var)
    edges = []
    for u in plan.units:
        direct_inputs = set()
        for o in connected_out[u.name]:
            dd = deps[u.name].get(o, set())
            direct_inputs |= set(u.in_names) if dd is None else dd
        u.dft = bool(direct_inputs & set(u.in_names))
        for name, (s, _) in zip(u.in_names, u.in_src):
            if name in direct_inputs:
                edges.append((s, u.name))
    order, loops = gauss_seidel_order([u.name for u in plan.units], edges)
    if order_override:
        if sorted(order_override) != sorted(order):
            raise MasterError(f"order {order_override!r}: must list every component once")
        order = list(order_override)
    gs = plan.algorithm == "gauss-seidel"
    plan.loops = loops
    plan.order = order if gs else [u.name for u in plan.units]
    pos = {n: i for i, n in enumerate(plan.order)}
    for u in plan.units:
        u.post_set = gs and u.dft and u.n_in > 0
        # theta = 0 and every source stepped before: the pre-step values
        # are the samples at t_n, which the post-step set already gave it.
        u.skip_pre = (u.post_set and not any(u.theta) and plan.lcm == 1
                      and all(pos[s] < pos[u.name] for s, _ in u.in_src))


def _refresh(plan, by_name, deps, consistent_outputs):
    """The FMUs re-read at a recording point and what they are re-read for.

    An output with direct feedthrough read after doStep reflects the inputs
    set before the step, not those at the recording time (Jacobi;
    Gauss-Seidel with a source later in the order, or without the post-step
    set because no connected output needs it).  Only what a recorded direct
    output needs, in the order of the graph of direct outputs, so a
    refreshed output is read after those it depends on."""
    direct = {}  # unit -> its gathered outputs that depend on a connected input
    for u in plan.units:
        connected = set(u.in_names)
        direct[u.name] = {o for o in u.out_names
                          if u.n_in and (deps[u.name].get(o, set()) is None
                                         or deps[u.name].get(o, set()) & connected)}

    def direct_sources(u, o):
        """(source, var) of the connected inputs output o of u depends on."""
        d = deps[u.name].get(o, set())
        return [sv for name, sv in zip(u.in_names, u.in_src) if d is None or name in d]

    # the direct outputs a recorded direct output depends on, transitively
    needed = {(inst, var) for inst, var in (c.split(".", 1) for c in plan.columns)
              if var in direct[inst]}
    todo = list(needed)
    while todo:
        inst, var = todo.pop()
        for src, v in direct_sources(by_name[inst], var):
            if v in direct[src] and (src, v) not in needed:
                needed.add((src, v))
                todo.append((src, v))
    edges = sorted({(src, inst) for inst, var in needed
                    for src, v in direct_sources(by_name[inst], var) if (src, v) in needed})
    refresh_order, _ = gauss_seidel_order([u.name for u in plan.units], edges)
    pos = {n: i for i, n in enumerate(plan.order)}
    changed = set()
    for name in refresh_order:
        u = by_name[name]
        mine = {var for inst, var in needed if inst == name}
        if not (consistent_outputs and mine):
            continue
        # read at t_n+1 with every input newest: a post-step set after all
        # its sources stepped, at a single rate (with step ratios the set
        # came at the start of its macro step)
        as_read = (u.post_set and u.ratio == 1
                   and all(pos[s] < pos[name] and by_name[s].ratio == 1 for s, _ in u.in_src))
        if as_read and not any(sv in changed for o in mine for sv in direct_sources(u, o)):
            continue
        changed |= {(name, o) for o in direct[name]}
        u.rf_names = sorted(mine)
        plan.refresh.append(name)


def _recording(plan, output_interval):
    """Recording stride and interval; raises MasterError."""
    macro = plan.lcm * plan.h
    oi = macro if output_interval is None else float(output_interval)
    k = oi / plan.h
    plan.stride = int(round(k))
    if not (math.isfinite(k) and plan.stride >= 1 and abs(k - plan.stride) < 1e-6 * k
            and plan.stride % plan.lcm == 0):
        raise MasterError(f"output_interval = {oi!r} s: allowed a positive multiple of "
                          f"the macro step {macro!r} s")
    plan.output_interval = plan.stride * plan.h


def build_plan(system: System, mds: dict, step: float | None = None,
               start_time: float | None = None, stop_time: float | None = None,
               algorithm: str = "gauss-seidel", extrapolation: str = "quadratic",
               evaluation_point=None, outputs: list | None = None,
               output_interval: float | None = None, order: list | None = None,
               input_derivatives: bool = True, consistent_outputs: bool = True) -> Plan:
    """The :class:`Plan` of running ``system`` with the master's options (see
    :class:`~orchestrator.cosim.master.Master`); ``mds``: component name ->
    :class:`ModelDescription`.  Raises :class:`MasterError` on the first
    problem."""
    h, t0, t_end, n_steps = _timing(system, step, start_time, stop_time, algorithm,
                                    extrapolation)
    units = _units(system, mds)
    lcm = 1
    for u in units:
        lcm = lcm * u.ratio // math.gcd(lcm, u.ratio)
    if n_steps % lcm:
        raise MasterError(f"the run ({n_steps} steps) must be a multiple of every "
                          f"macro step (step_ratio least common multiple {lcm})")
    plan = Plan(system, h, t0, t_end, n_steps, algorithm, extrapolation,
                DEGREE[extrapolation], lcm, units)
    by_name = {u.name: u for u in units}
    plan.columns = _connect(system, mds, by_name, outputs)
    col = 0
    for u in units:
        u.col0 = col
        col += u.n_out
    plan.n_cols = col
    colof = {(u.name, n): u.col0 + i for u in units for i, n in enumerate(u.out_names)}
    plan.rec_cols = np.array([colof[tuple(c.split(".", 1))] for c in plan.columns],
                             dtype=np.intp)
    plan.n_inputs = sum(u.n_in for u in units)
    for u in units:
        u.src_cols = np.array([colof[s] for s in u.in_src], dtype=np.intp)
        _inputs_plan(u, plan.degree, evaluation_point, input_derivatives)
    deps = {u.name: _dependencies(u) for u in units}
    _feedthrough(plan, by_name, deps, order)
    _refresh(plan, by_name, deps, consistent_outputs)
    _recording(plan, output_interval)
    return plan
