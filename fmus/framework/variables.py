"""Declarative FMU variable table and FMI units.

Every FMU declares its interface once, as a tuple of :class:`Var`.  The
pythonfmu registration, range checks, the completed modelDescription.xml and
the variable table in each FMU's README all derive from it.

This module is shipped inside every FMU: it imports the standard library
only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Var", "UNITS", "FmuInputError", "markdown_table", "check_table",
           "ANNOTATION_TOOL"]

#: Tool name of our annotations in the modelDescription (FMI 2.0
#: ``fmi2Annotation``; other tools ignore them).
ANNOTATION_TOOL = "shimmy-cosim"

CAUSALITIES = ("parameter", "input", "output", "local")
KINDS = ("Real", "Integer", "Boolean", "String")


class FmuInputError(ValueError):
    """A parameter or input value is not allowed (name, value and range in
    the message)."""


#: FMI unit name -> (factor, offset, base-unit exponents).  Exponents are
#: for kg, m, s, rad; the value in SI = factor * value + offset.
UNITS = {
    "1": (1.0, 0.0, {}),
    "m": (1.0, 0.0, {"m": 1}),
    "m/s": (1.0, 0.0, {"m": 1, "s": -1}),
    "m/s2": (1.0, 0.0, {"m": 1, "s": -2}),
    "km/h": (1.0 / 3.6, 0.0, {"m": 1, "s": -1}),
    "rad": (1.0, 0.0, {"rad": 1}),
    "rad/s": (1.0, 0.0, {"rad": 1, "s": -1}),
    "rad/s2": (1.0, 0.0, {"rad": 1, "s": -2}),
    "s": (1.0, 0.0, {"s": 1}),
    "Hz": (1.0, 0.0, {"s": -1}),
    "kg": (1.0, 0.0, {"kg": 1}),
    "g": (1e-3, 0.0, {"kg": 1}),
    "kg.m2": (1.0, 0.0, {"kg": 1, "m": 2}),
    "kg.m": (1.0, 0.0, {"kg": 1, "m": 1}),
    "N": (1.0, 0.0, {"kg": 1, "m": 1, "s": -2}),
    "N/m": (1.0, 0.0, {"kg": 1, "s": -2}),
    "N/s": (1.0, 0.0, {"kg": 1, "m": 1, "s": -3}),
    "N/s2": (1.0, 0.0, {"kg": 1, "m": 1, "s": -4}),
    "N.s/m": (1.0, 0.0, {"kg": 1, "s": -1}),
    "N/rad": (1.0, 0.0, {"kg": 1, "m": 1, "s": -2, "rad": -1}),
    "N.m": (1.0, 0.0, {"kg": 1, "m": 2, "s": -2}),
    "N.m/rad": (1.0, 0.0, {"kg": 1, "m": 2, "s": -2, "rad": -1}),
    "N.m.s/rad": (1.0, 0.0, {"kg": 1, "m": 2, "s": -1, "rad": -1}),
    "m/rev": (1.0 / (2.0 * math.pi), 0.0, {"m": 1, "rad": -1}),
    "m3": (1.0, 0.0, {"m": 3}),
    "1/m": (1.0, 0.0, {"m": -1}),
}


@dataclass(frozen=True)
class Var:
    """One FMU variable.

    Parameters
    ----------
    name : str
        FMI name (structured naming: dots and ``[i]`` allowed).
    causality : {"parameter", "input", "output", "local"}
    unit : str
        Key of :data:`UNITS` ("1" for dimensionless); ignored for
        non-Real kinds.
    description : str
    start : float, int, bool or str
        Start value (parameters, inputs; outputs' initial value).
    min, max : float
        Allowed closed range, checked on every set and at initialization.
    kind : {"Real", "Integer", "Boolean", "String"}
    variability : str, optional
        Default: ``fixed`` for parameters, ``continuous`` (Real) or
        ``discrete`` for inputs, outputs and locals.
    exclusive_min : bool
        The minimum itself is not allowed (e.g. a mass > 0).
    choices : tuple of str, optional
        Allowed values of a String variable.
    evaluation_point : float, optional
        Inputs only: where in a communication step, as a fraction of it
        (0 = start, 1 = end), a master that holds the input constant over
        the step should sample it, because of how the FMU integrates it
        (e.g. 0 for a value the FMU extrapolates itself from the step
        start).  None: the master's default (:data:`ANNOTATION_TOOL`
        annotation absent).  Written into the modelDescription as the tool
        annotation ``<Tool name="shimmy-cosim"><HeldInput
        evaluationPoint="..."/></Tool>`` of the variable.
    """

    name: str
    causality: str
    unit: str
    description: str
    start: object = 0.0
    min: float = -math.inf
    max: float = math.inf
    kind: str = "Real"
    variability: str | None = None
    exclusive_min: bool = False
    choices: tuple | None = None
    evaluation_point: float | None = None

    def __post_init__(self):
        if self.causality not in CAUSALITIES:
            raise ValueError(f"{self.name}: causality {self.causality!r} not in {CAUSALITIES}")
        if self.kind not in KINDS:
            raise ValueError(f"{self.name}: kind {self.kind!r} not in {KINDS}")
        if self.kind == "Real" and self.unit not in UNITS:
            raise ValueError(f"{self.name}: unit {self.unit!r} is not in UNITS")
        if self.kind in ("Real", "Integer"):
            self.check(self.start)
        if self.evaluation_point is not None and not (
                self.causality == "input" and self.kind == "Real"
                and 0.0 <= self.evaluation_point <= 1.0):
            raise ValueError(f"{self.name}: evaluation_point {self.evaluation_point!r} needs a "
                             "Real input and a value in [0, 1]")

    @property
    def fmi_variability(self):
        if self.variability:
            return self.variability
        if self.causality == "parameter":
            return "fixed"
        return "continuous" if self.kind == "Real" else "discrete"

    def range_text(self):
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.kind == "Boolean":
            return "true or false"
        lo = ("(" if self.exclusive_min else "[") + (f"{self.min:g}" if math.isfinite(self.min)
                                                     else "-inf")
        hi = (f"{self.max:g}" if math.isfinite(self.max) else "inf") + "]"
        return f"{lo}, {hi}" + (f" {self.unit}" if self.kind == "Real" and self.unit != "1" else "")

    def check(self, value):
        """Return ``value`` converted to the variable's kind, or raise
        :class:`FmuInputError` naming the variable, value and range."""
        if self.kind == "String":
            value = str(value)
            if self.choices and value not in self.choices:
                raise FmuInputError(f"{self.name} = {value!r} is not allowed: {self.range_text()}")
            return value
        if self.kind == "Boolean":
            return bool(value)
        try:
            x = float(value)
        except (TypeError, ValueError):
            raise FmuInputError(f"{self.name} = {value!r} is not a number") from None
        if not math.isfinite(x):
            raise FmuInputError(f"{self.name} = {x!r} is not finite: allowed {self.range_text()}")
        low_bad = x <= self.min if self.exclusive_min else x < self.min
        if low_bad or x > self.max:
            raise FmuInputError(f"{self.name} = {x!r} is out of range: allowed {self.range_text()}")
        return int(x) if self.kind == "Integer" else x


def check_table(variables):
    """Raise ValueError on duplicate names in a variable table."""
    seen = set()
    for v in variables:
        if v.name in seen:
            raise ValueError(f"variable {v.name!r} declared twice")
        seen.add(v.name)
    return variables


def markdown_table(variables):
    """The README variable table (Markdown) of an FMU."""
    rows = ["| name | causality | unit | start | range | description |",
            "|---|---|---|---|---|---|"]
    for v in variables:
        unit = v.unit if v.kind == "Real" else v.kind
        start = repr(v.start) if v.kind == "String" else f"{v.start:g}" if v.kind != "Boolean" \
            else str(bool(v.start)).lower()
        desc = v.description
        if v.evaluation_point is not None:
            desc += f"; a master holding it over a step samples it at {v.evaluation_point:g} of the step"
        rows.append(f"| `{v.name}` | {v.causality} | {unit} | {start} | {v.range_text()} "
                    f"| {desc} |")
    return "\n".join(rows) + "\n"
