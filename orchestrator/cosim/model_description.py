"""The one reader of an FMU's ``modelDescription.xml`` (FMI 2.0).

The master, the SSP validation and ``shimmy validate`` all read an FMU
through :func:`read_model_description`: one ElementTree parse of the XML in
the archive (or in an extracted FMU folder), cached by path, modification
time and size.  What it keeps:

- every ``ScalarVariable`` as a :class:`Variable` (name, causality,
  variability, type, start, min, max, value reference; the FMI 2.0 defaults
  ``causality="local"``, ``variability="continuous"`` filled in);
- ``ModelStructure/Outputs``: output name -> the names of the variables it
  depends on directly, or ``None`` when the ``dependencies`` attribute is
  absent (FMI 2.0, section 2.2.8: then it depends on every input and state);
- the ``CoSimulation`` element (model identifier, ``canInterpolateInputs``);
- the ``shimmy-cosim`` tool annotation ``HeldInput evaluationPoint="..."``
  of a variable (:data:`fmus.framework.variables.ANNOTATION_TOOL`), kept as
  its text: the master checks it (a number in 0..1 on a Real input).

No schema validation: a description that is not well-formed XML, or whose
root is not ``fmiModelDescription`` with ``ModelVariables``, raises
:class:`ModelDescriptionError`.  Nothing here imports fmpy or pythonfmu.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree as ET

from fmus.framework.variables import ANNOTATION_TOOL

__all__ = ["ModelDescriptionError", "Variable", "ModelDescription", "read_model_description",
           "parse_model_description", "TYPES", "parse_value"]

#: The FMI 2.0 scalar types (a ``ScalarVariable``'s type element).
TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration")


class ModelDescriptionError(Exception):
    """An FMU has no readable FMI 2.0 modelDescription.xml; the message names
    the file."""


@dataclass(frozen=True)
class Variable:
    """One scalar variable of a modelDescription (FMI 2.0 defaults filled).

    Attributes
    ----------
    name : str
    causality : str
        parameter, calculatedParameter, input, output, local, independent.
    variability : str
        constant, fixed, tunable, discrete, continuous.
    type : str
        Real, Integer, Boolean, String, Enumeration.
    start : float, int, bool, str or None
        None when the modelDescription gives none (the text when it cannot
        be parsed as the type).
    min, max : float or None
    value_reference : int or None
    held_input : str or None
        Text of the ``shimmy-cosim`` ``HeldInput evaluationPoint``
        annotation, None without one.
    """

    name: str
    causality: str
    variability: str
    type: str
    start: object = None
    min: float | None = None
    max: float | None = None
    value_reference: int | None = None
    held_input: str | None = None


@dataclass(frozen=True)
class ModelDescription:
    """What the master and the validation need of one FMU.

    Attributes
    ----------
    source : str
        The file (or folder) it was read from.
    model_name, guid : str
    model_identifier : str or None
        Of the ``CoSimulation`` element; None for an FMU without one.
    can_interpolate_inputs : bool
    variables : dict
        Name -> :class:`Variable`, in file order.
    dependencies : dict
        Output name -> frozenset of the variable names it depends on
        directly, or None (depends on all), in ``ModelStructure`` order.
    """

    source: str
    model_name: str
    guid: str
    model_identifier: str | None
    can_interpolate_inputs: bool
    variables: dict = field(default_factory=dict)
    dependencies: dict = field(default_factory=dict)

    @property
    def co_simulation(self) -> bool:
        """True when the FMU has a ``CoSimulation`` element."""
        return self.model_identifier is not None

    def held_inputs(self) -> dict:
        """Variable name -> text of its ``HeldInput`` annotation."""
        return {v.name: v.held_input for v in self.variables.values()
                if v.held_input is not None}


def parse_value(vtype: str, text: str):
    """``text`` as a value of the FMI type ``vtype``; raises ValueError."""
    if vtype == "Real":
        return float(text)
    if vtype in ("Integer", "Enumeration"):
        return int(text)
    if vtype == "Boolean":
        t = text.strip().lower()
        if t in ("true", "1"):
            return True
        if t in ("false", "0"):
            return False
        raise ValueError(f"not a Boolean: {text!r}")
    return text


def _float_or_none(text):
    try:
        return None if text is None else float(text)
    except ValueError:
        return None


def _held_input(sv):
    for tool in sv.findall("Annotations/Tool"):
        if tool.get("name") == ANNOTATION_TOOL:
            held = tool.find("HeldInput")
            if held is not None:
                # an annotation without the attribute is reported by the
                # master as a garbled value, not ignored
                return held.get("evaluationPoint", "")
    return None


def _variable(sv):
    tchild = next((c for c in sv if c.tag in TYPES), None)
    if tchild is None or "name" not in sv.attrib:
        return None
    vtype = tchild.tag
    start = tchild.get("start")
    if start is not None:
        try:
            start = parse_value(vtype, start)
        except ValueError:
            pass
    vr = sv.get("valueReference")
    try:
        vr = None if vr is None else int(vr)
    except ValueError:
        vr = None
    return Variable(sv.get("name"), sv.get("causality", "local"),
                    sv.get("variability", "continuous"), vtype, start,
                    _float_or_none(tchild.get("min")), _float_or_none(tchild.get("max")),
                    vr, _held_input(sv))


def parse_model_description(xml: bytes | str, source: str = "<memory>") -> ModelDescription:
    """A :class:`ModelDescription` from the text of a modelDescription.xml
    (``source`` names it in messages)."""
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        raise ModelDescriptionError(f"{source}: no readable modelDescription.xml "
                                    f"({exc})") from None
    mv = root.find("ModelVariables")
    if root.tag != "fmiModelDescription" or mv is None:
        raise ModelDescriptionError(f"{source}: modelDescription.xml is not an FMI 2.0 "
                                    "model description")
    by_index = []  # 1-based indices of ModelStructure refer to this list
    variables = {}
    for sv in mv:
        if sv.tag != "ScalarVariable":
            continue
        v = _variable(sv)
        by_index.append(v)
        if v is not None:
            variables[v.name] = v
    dependencies = {}
    outputs = root.find("ModelStructure/Outputs")
    for unk in ([] if outputs is None else outputs):
        try:
            out = by_index[int(unk.get("index")) - 1]
            deps = unk.get("dependencies")
            names = None if deps is None else frozenset(
                by_index[int(i) - 1].name for i in deps.split())
        except (TypeError, ValueError, IndexError, AttributeError):
            raise ModelDescriptionError(f"{source}: ModelStructure/Outputs: bad index in "
                                        f"{ET.tostring(unk, encoding='unicode').strip()}") \
                from None
        if out is not None:
            dependencies[out.name] = names
    cs = root.find("CoSimulation")
    return ModelDescription(
        str(source), root.get("modelName", ""), root.get("guid", ""),
        None if cs is None else cs.get("modelIdentifier", ""),
        cs is not None and cs.get("canInterpolateInputs", "false").strip().lower()
        in ("true", "1"),
        variables, dependencies)


_CACHE = {}


def read_model_description(fmu: str | Path) -> ModelDescription:
    """The :class:`ModelDescription` of an FMU file or an extracted FMU
    folder (cached by path, modification time and size); raises
    :class:`ModelDescriptionError` if it has none that is readable."""
    fmu = Path(fmu)
    try:
        st = fmu.stat()
    except OSError as exc:
        raise ModelDescriptionError(f"{fmu}: {exc.strerror}") from None
    key = (str(fmu.resolve()), st.st_mtime_ns, st.st_size)
    if key in _CACHE:
        return _CACHE[key]
    try:
        if fmu.is_dir():
            xml = (fmu / "modelDescription.xml").read_bytes()
        else:
            with zipfile.ZipFile(fmu) as z:
                xml = z.read("modelDescription.xml")
    except (OSError, KeyError, zipfile.BadZipFile) as exc:
        raise ModelDescriptionError(f"{fmu}: no readable modelDescription.xml "
                                    f"({exc})") from None
    md = parse_model_description(xml, str(fmu))
    _CACHE[key] = md
    return md
