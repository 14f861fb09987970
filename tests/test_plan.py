"""The run plan and the shared checks (orchestrator.cosim.plan) on synthetic
model descriptions: no FMU is built or instantiated.

The truth of each case is written by hand from FMI 2.0 and the plan's
rules: which variables depend on which (``ModelStructure/Outputs``), hence
which connections are direct, hence the order and the loops; and which
bindings and connections break the causality and type rules.  The SSP
validation gets the same descriptions as extracted-FMU folders (a
modelDescription.xml alone), so both callers are checked on one input."""

import pytest

from orchestrator.cosim.model_description import (
    ModelDescriptionError,
    parse_model_description,
    read_model_description,
)
from orchestrator.cosim.plan import (
    MasterError,
    binding_problems,
    build_plan,
    connection_problems,
    gauss_seidel_order,
    held_input_points,
)
from orchestrator.cosim.ssp import validate_system
from orchestrator.cosim.system import Component, Connection, Experiment, System


def _xml(name, variables, outputs=(), interpolate=False):
    """A modelDescription.xml: ``variables`` are (name, causality, type,
    extra attributes of the ScalarVariable, start); ``outputs`` are
    (output name, dependency names or None for 'no attribute')."""
    index = {v[0]: i + 1 for i, v in enumerate(variables)}
    svs = []
    for i, (vname, caus, vtype, extra, start) in enumerate(variables):
        st = "" if start is None else f' start="{start}"'
        svs.append(f'<ScalarVariable name="{vname}" valueReference="{i}" causality="{caus}" '
                   f'{extra}><{vtype}{st}/></ScalarVariable>')
    unknowns = []
    for oname, deps in outputs:
        d = "" if deps is None else f' dependencies="{" ".join(str(index[x]) for x in deps)}"'
        unknowns.append(f'<Unknown index="{index[oname]}"{d}/>')
    return (f'<?xml version="1.0"?><fmiModelDescription fmiVersion="2.0" modelName="{name}" '
            f'guid="{{g-{name}}}"><CoSimulation modelIdentifier="{name}" '
            f'canInterpolateInputs="{str(interpolate).lower()}"/>'
            f'<ModelVariables>{"".join(svs)}</ModelVariables><ModelStructure><Outputs>'
            f'{"".join(unknowns)}</Outputs></ModelStructure></fmiModelDescription>')


# Feedthrough: y = f(u) (direct).  State: y depends on no input (empty list).
FEEDTHROUGH = _xml("Feedthrough", [("u", "input", "Real", "", "0"),
                                   ("y", "output", "Real", "", None),
                                   ("k", "calculatedParameter", "Real", 'variability="fixed"',
                                    None),
                                   ("n", "parameter", "Integer", 'variability="fixed"', "1")],
                   [("y", ["u"])])
STATE = _xml("State", [("u", "input", "Real", "", "0"), ("y", "output", "Real", "", None)],
             [("y", [])])


def _folder(tmp_path, name, xml):
    d = tmp_path / name
    d.mkdir()
    (d / "modelDescription.xml").write_text(xml)
    return str(d)


def _system(tmp_path, kinds, connections, params=None):
    """Components name -> xml (written as FMU folders), the System and the
    model descriptions read back."""
    comps = [Component(n, _folder(tmp_path, n, xml), dict((params or {}).get(n, {})))
             for n, xml in kinds.items()]
    system = System("s", comps, [Connection(*c) for c in connections],
                    Experiment(0.0, 0.01, 1e-3))
    return system, {c.name: read_model_description(c.source) for c in comps}


def test_model_description_reader():
    md = parse_model_description(_xml("M", [("u", "input", "Real", "", "0.5"),
                                            ("v", "input", "Real", "", None),
                                            ("y", "output", "Real", "", None),
                                            ("z", "output", "Real", "", None),
                                            ("w", "output", "Real", "", None)],
                                      [("y", ["u"]), ("z", None), ("w", [])],
                                      interpolate=True))
    assert md.co_simulation and md.model_identifier == "M" and md.can_interpolate_inputs
    assert md.variables["u"].start == 0.5 and md.variables["v"].start is None
    assert md.variables["y"].value_reference == 2
    assert md.variables["y"].variability == "continuous"  # FMI 2.0 default
    # no attribute: depends on everything; an empty one: on nothing
    assert md.dependencies == {"y": {"u"}, "z": None, "w": frozenset()}
    with pytest.raises(ModelDescriptionError, match="not an FMI 2.0"):
        parse_model_description("<other/>")
    with pytest.raises(ModelDescriptionError, match="no readable"):
        parse_model_description("<fmiModelDescription")


def test_held_input_annotation():
    xml = _xml("H", [("u", "input", "Real", "", "0"), ("y", "output", "Real", "", None)],
               [("y", [])])
    ann = ('<Annotations><Tool name="shimmy-cosim"><HeldInput evaluationPoint="{}"/></Tool>'
           '</Annotations>')
    good = xml.replace('<Real start="0"/>', '<Real start="0"/>' + ann.format("0.25"))
    assert held_input_points(parse_model_description(good)) == {"u": 0.25}
    bad = xml.replace('<Real start="0"/>', '<Real start="0"/>' + ann.format("2"))
    with pytest.raises(MasterError, match=r"evaluationPoint='2' on 'u'"):
        held_input_points(parse_model_description(bad))


def test_order_and_algebraic_loop(tmp_path):
    """a (state) -> b (feedthrough) -> c (feedthrough) -> a: one direct
    chain, no loop, order a, b, c.  Closing c -> b through b's direct input
    makes b, c a loop (appended in system order)."""
    system, mds = _system(tmp_path, {"c": FEEDTHROUGH, "b": FEEDTHROUGH, "a": STATE},
                          [("a", "y", "b", "u"), ("b", "y", "c", "u"), ("c", "y", "a", "u")])
    plan = build_plan(system, mds)
    assert plan.order == ["a", "b", "c"] and plan.loops == []
    assert {u.name for u in plan.units if u.dft} == {"b", "c"}
    # Jacobi steps in system order
    assert build_plan(system, mds, algorithm="jacobi").order == ["c", "b", "a"]
    (tmp_path / "2").mkdir()
    system2, mds2 = _system(tmp_path / "2", {"a": STATE, "b": FEEDTHROUGH, "c": FEEDTHROUGH},
                            [("a", "y", "b", "u"), ("b", "y", "c", "u"), ("c", "y", "b", "u")])
    # b.u is driven twice now: both callers say so
    with pytest.raises(MasterError, match="b.u is already connected to a.y"):
        build_plan(system2, mds2)
    system2.connections = [Connection("b", "y", "c", "u"), Connection("c", "y", "b", "u")]
    plan = build_plan(system2, mds2)
    assert plan.loops == ["b", "c"] and plan.order == ["a", "b", "c"]


def test_self_loop_is_an_algebraic_loop(tmp_path):
    """b.y -> b.u with y = f(u): a loop of one FMU.  It keeps its place in
    the order (nothing else must precede it) and is reported."""
    system, mds = _system(tmp_path, {"a": STATE, "b": FEEDTHROUGH},
                          [("a", "y", "a", "u"), ("b", "y", "b", "u")])
    plan = build_plan(system, mds)
    assert plan.loops == ["b"]  # a's output does not depend on its input
    assert plan.order == ["a", "b"]
    assert gauss_seidel_order(["x", "y"], [("y", "y"), ("y", "x")]) == (["y", "x"], ["y"])


def test_calculated_parameter_start_rejected_by_both(tmp_path):
    """A calculatedParameter is not an output: neither the master nor the
    validation accepts it as a connection start (FMI 2.0 couples outputs to
    inputs), with one message."""
    system, mds = _system(tmp_path, {"a": FEEDTHROUGH, "b": STATE}, [("a", "k", "b", "u"),
                                                                     ("b", "y", "a", "u")])
    want = "connection a.k -> b.u: causality mismatch: start a.k is 'calculatedParameter'; " \
           "it must be an output"
    assert validate_system(system) == [want]
    with pytest.raises(MasterError) as exc:
        build_plan(system, mds)
    assert str(exc.value) == want


def test_causality_and_type_mismatches(tmp_path):
    """Output to output, input as a start, an Integer parameter as an end,
    and bindings of the wrong causality or type: the problems, each named,
    the same list for the master (first one raised) and the validation."""
    system, mds = _system(tmp_path, {"a": FEEDTHROUGH, "b": STATE},
                          [("a", "y", "b", "y"), ("b", "u", "a", "n")],
                          params={"a": {"y": 1.0, "n": 1.5, "k": 2.0}, "b": {"u": 3}})
    found, _ = connection_problems(system, mds)
    assert found == [
        "connection a.y -> b.y: causality mismatch: end b.y is 'output'; it must be an input",
        "connection b.u -> a.n: causality mismatch: start b.u is 'input'; it must be an output",
        "connection b.u -> a.n: causality mismatch: end a.n is 'parameter'; it must be an "
        "input",
        "connection b.u -> a.n: type mismatch: Real b.u -> Integer a.n",
    ]
    a_binds = binding_problems(system.component("a"), mds["a"])
    assert a_binds == [
        "parameter binding a.y: causality mismatch: the variable is 'output'; a binding "
        "needs a parameter (or an input)",
        "parameter binding a.n: type mismatch: Real value for Integer variable",
        "parameter binding a.k: causality mismatch: the variable is 'calculatedParameter'; "
        "a binding needs a parameter (or an input)",
    ]
    # an Integer value for a Real input is exact
    assert binding_problems(system.component("b"), mds["b"]) == []
    assert validate_system(system) == a_binds + found
    with pytest.raises(MasterError) as exc:
        build_plan(system, mds)
    assert str(exc.value) == a_binds[0]


def test_real_only_and_unset_inputs(tmp_path):
    """The master couples Real variables only (a master limit, on top of the
    shared rules); an input without start, binding or connection cannot be
    run by either caller."""
    nostart = _xml("N", [("u", "input", "Real", "", None), ("y", "output", "Real", "", None),
                         ("i", "input", "Integer", "", "0"), ("j", "output", "Integer", "",
                                                              None)],
                   [("y", []), ("j", [])])
    system, mds = _system(tmp_path, {"a": nostart}, [])
    want = "input a.u: not connected and has no start value"
    assert validate_system(system) == [want]
    with pytest.raises(MasterError, match=want):
        build_plan(system, mds)
    system.connections = [Connection("a", "y", "a", "u"), Connection("a", "j", "a", "i")]
    assert validate_system(system) == []
    with pytest.raises(MasterError, match="a.j is Integer; the master couples Real variables"):
        build_plan(system, mds)
