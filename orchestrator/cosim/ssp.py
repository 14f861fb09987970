"""SSP 1.0 system files: write, read and validate a :class:`System`.

A ``.ssp`` is a zip archive with ``SystemStructure.ssd`` at its root and the
FMUs under ``resources/``; a ``.ssd`` on its own names its FMUs relative to
its folder.  What is written is the dialect libcosim's SSP loader
(``src/cosim/ssp/ssp_parser.cpp``) accepts, which is plain SSP 1.0:

- the namespace prefixes are exactly ``ssd:``, ``ssc:``, ``ssv:`` and
  ``osp:`` (libcosim reads the XML with boost property_tree, which matches
  the prefixed tag names literally, not the namespace URIs);
- ``ssd:SystemStructureDescription`` needs ``name`` and ``version``,
  ``ssd:System`` needs ``name``;
- every child of ``ssd:Elements`` is taken as a component (``name``,
  ``source`` relative to the ``.ssd``); a connection may only name
  connectors declared in ``ssd:Connectors`` (``kind`` plus one of
  ``ssc:Real|Integer|Boolean|String``);
- parameter values are an inline ``ssd:ParameterBinding/ssd:ParameterValues/
  ssv:ParameterSet`` (``name`` required) or ``ssd:ParameterBinding
  source="x.ssv"`` (relative to the ``.ssd``); libcosim applies only the
  first parameter set of a component, and a binding it cannot apply
  (unknown name, wrong type, not a parameter or input) is only logged as a
  warning and skipped -- which is why :func:`validate_system` checks them;
- the base step is the annotation ``ssc:Annotation
  type="com.opensimulationplatform"`` / ``osp:Algorithm`` /
  ``osp:FixedStepAlgorithm baseStepSize="..."`` inside
  ``ssd:DefaultExperiment``: without it ``CosimExecution.from_ssp_file``
  has no algorithm; a per-component ``osp:StepSizeHint value="..."``
  (seconds) becomes libcosim's step decimation factor (our ``step_ratio``).

fmpy's ``fmpy.ssp`` ignores parameter bindings and ``DefaultExperiment``;
:func:`read_system` reads both.  The FMUs' modelDescription.xml is read by
:mod:`orchestrator.cosim.model_description`; :func:`validate_system` applies
the rules the master applies (:mod:`orchestrator.cosim.plan`).  Nothing
here imports pythonfmu.
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import quote, unquote, urlparse
from xml.etree import ElementTree as ET

from orchestrator.cosim.files import atomic_write
from orchestrator.cosim.model_description import (
    ModelDescriptionError,
    Variable,
    parse_value,
    read_model_description,
)
from orchestrator.cosim.plan import (
    binding_problems,
    connection_problems,
    python_type,
    unset_input_problems,
)
from orchestrator.cosim.system import Component, Connection, Experiment, System

__all__ = ["SspError", "Variable", "SspDocument", "NS", "write_ssd", "write_ssp",
           "read_system", "read_document", "validate_system", "validate_file",
           "model_variables", "SSD_NAME"]

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
SSD_NAME = "SystemStructure.ssd"
FMU_TYPE = "application/x-fmu-sharedlibrary"
OSP_ANNOTATION = "com.opensimulationplatform"
TYPES = ("Real", "Integer", "Boolean", "String")

for _prefix, _uri in NS.items():  # the prefixes libcosim matches literally
    ET.register_namespace(_prefix, _uri)


class SspError(Exception):
    """An SSP/SSD file (or an FMU it names) cannot be read or written; the
    message names the file and the element."""


def _q(prefix, tag):
    return f"{{{NS[prefix]}}}{tag}"


# --------------------------------------------------------------- FMU variables

def model_variables(fmu: str | Path) -> dict:
    """Variable name -> :class:`~orchestrator.cosim.model_description.Variable`
    of an FMU file (or an extracted FMU folder); raises :class:`SspError` if
    it has no readable modelDescription.xml."""
    try:
        return read_model_description(fmu).variables
    except ModelDescriptionError as exc:
        raise SspError(str(exc)) from None


def _coerce(value, vtype):
    """``value`` as the FMU's type ``vtype`` when that loses nothing, else
    unchanged (validation then reports the mismatch)."""
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        value = value.item()
    ptype = python_type(value)
    if vtype == "Real" and ptype == "Integer":
        return float(value)
    if vtype == "Integer" and ptype == "Real" and math.isfinite(value) \
            and float(value).is_integer():
        return int(value)
    return value


def _format_value(vtype, value, where):
    if vtype == "Real":
        v = float(value)
        if not math.isfinite(v):
            raise SspError(f"{where}: {v} cannot be written (libcosim reads finite numbers only)")
        return repr(v)
    if vtype == "Integer":
        return str(int(value))
    if vtype == "Boolean":
        return "true" if value else "false"
    return str(value)


# ------------------------------------------------------------------- writing

def _source_uri(path):
    return quote(str(path).replace(os.sep, "/"), safe="/:._-~")


def _ssd_bytes(system, sources):
    """The ``SystemStructure.ssd`` of ``system``; ``sources``: component
    name -> source URI written for it."""
    root = ET.Element(_q("ssd", "SystemStructureDescription"),
                      {"name": system.name, "version": "1.0",
                       "generationTool": "shimmy-cosim"})
    sysel = ET.SubElement(root, _q("ssd", "System"), {"name": system.name})
    elements = ET.SubElement(sysel, _q("ssd", "Elements"))
    for comp in system.components:
        variables = _variables_for_write(comp)
        cel = ET.SubElement(elements, _q("ssd", "Component"),
                            {"name": comp.name, "source": sources[comp.name], "type": FMU_TYPE})
        connectors = ET.SubElement(cel, _q("ssd", "Connectors"))
        for v in variables.values():
            if v.causality in ("input", "output") or (
                    v.causality == "parameter" and v.name in comp.parameters):
                if v.type not in TYPES:  # libcosim cannot read ssc:Enumeration
                    continue
                kel = ET.SubElement(connectors, _q("ssd", "Connector"),
                                    {"name": v.name, "kind": v.causality})
                ET.SubElement(kel, _q("ssc", v.type))
        if comp.parameters:
            bindings = ET.SubElement(cel, _q("ssd", "ParameterBindings"))
            binding = ET.SubElement(bindings, _q("ssd", "ParameterBinding"))
            values = ET.SubElement(binding, _q("ssd", "ParameterValues"))
            pset = ET.SubElement(values, _q("ssv", "ParameterSet"),
                                 {"version": "1.0", "name": f"{comp.name}_parameters"})
            params = ET.SubElement(pset, _q("ssv", "Parameters"))
            for pname, value in comp.parameters.items():
                var = variables.get(pname)
                value = _coerce(value, var.type) if var is not None else value
                vtype = python_type(value)
                if vtype not in TYPES:
                    raise SspError(f"component {comp.name!r}: parameter {pname!r}: cannot "
                                   f"write a value of type {vtype}")
                pel = ET.SubElement(params, _q("ssv", "Parameter"), {"name": pname})
                ET.SubElement(pel, _q("ssv", vtype),
                              {"value": _format_value(vtype, value,
                                                      f"{comp.name}.{pname}")})
        ratio = int(comp.step_ratio)
        if ratio != 1:
            ann = ET.SubElement(ET.SubElement(cel, _q("ssd", "Annotations")),
                                _q("ssc", "Annotation"), {"type": OSP_ANNOTATION})
            ET.SubElement(ann, _q("osp", "StepSizeHint"),
                          {"value": repr(ratio * float(system.experiment.step))})
    cons = ET.SubElement(sysel, _q("ssd", "Connections"))
    for c in system.connections:
        ET.SubElement(cons, _q("ssd", "Connection"),
                      {"startElement": c.start, "startConnector": c.start_var,
                       "endElement": c.end, "endConnector": c.end_var})
    exp = system.experiment
    de = ET.SubElement(root, _q("ssd", "DefaultExperiment"),
                       {"startTime": repr(float(exp.start)), "stopTime": repr(float(exp.stop))})
    ann = ET.SubElement(ET.SubElement(de, _q("ssd", "Annotations")),
                        _q("ssc", "Annotation"), {"type": OSP_ANNOTATION})
    ET.SubElement(ET.SubElement(ann, _q("osp", "Algorithm")),
                  _q("osp", "FixedStepAlgorithm"), {"baseStepSize": repr(float(exp.step))})
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def _variables_for_write(comp):
    try:
        return model_variables(comp.source)
    except SspError as exc:
        raise SspError(f"component {comp.name!r}: {exc}") from None


def _check_writable(system):
    names = [c.name for c in system.components]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise SspError(f"duplicate component names: {', '.join(dup)}")
    for c in system.components:
        if int(c.step_ratio) < 1:
            raise SspError(f"component {c.name!r}: step_ratio {c.step_ratio} must be >= 1")


def write_ssd(system: System, path: str | Path) -> Path:
    """Write ``system`` as a ``.ssd`` whose FMU sources are relative to the
    ``.ssd``'s folder (written atomically)."""
    path = Path(path)
    _check_writable(system)
    base = path.parent.resolve()
    sources = {}
    for c in system.components:
        src = Path(c.source).resolve()
        try:
            rel = os.path.relpath(src, base)
        except ValueError:  # another drive
            rel = src.as_uri()
        sources[c.name] = _source_uri(rel)
    data = _ssd_bytes(system, sources)
    atomic_write(path, lambda tmp: Path(tmp).write_bytes(data))
    return path


def write_ssp(system: System, path: str | Path) -> Path:
    """Write ``system`` as a self-contained ``.ssp``: ``SystemStructure.ssd``
    at the root, each distinct FMU once under ``resources/`` (written
    atomically)."""
    path = Path(path)
    _check_writable(system)
    resources = {}  # resolved FMU path -> archive name
    used = set()
    sources = {}
    for c in system.components:
        src = Path(c.source).resolve()
        if not src.is_file():
            raise SspError(f"component {c.name!r}: FMU not found: {c.source}")
        if src not in resources:
            stem, n = src.stem, 1
            name = f"{stem}.fmu"
            while name in used:
                n += 1
                name = f"{stem}_{n}.fmu"
            used.add(name)
            resources[src] = f"resources/{name}"
        sources[c.name] = _source_uri(resources[src])
    data = _ssd_bytes(system, sources)

    def write(tmp):
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr(SSD_NAME, data)
            for src, arcname in resources.items():
                z.write(src, arcname, compress_type=zipfile.ZIP_STORED)  # FMUs are zips

    atomic_write(path, write)
    return path


# ------------------------------------------------------------------- reading

@dataclass
class SspDocument:
    """What a file says beyond the :class:`System`: the declared connectors
    ((element, name) -> (kind, type)) and the declared type of each bound
    parameter ((element, name) -> type), for validation."""

    system: System
    path: Path
    connectors: dict = field(default_factory=dict)
    binding_types: dict = field(default_factory=dict)


def _attr(el, name, where):
    value = el.get(name)
    if value is None:
        raise SspError(f"{where}: <{_local(el.tag)}> has no {name!r} attribute")
    return value


def _local(tag):
    return tag.rsplit("}", 1)[-1]


def _parse_xml(path, what):
    try:
        return ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise SspError(f"{path}: not a valid {what} XML file ({exc})") from None
    except OSError as exc:
        raise SspError(f"{path}: {exc.strerror or exc}") from None


def _float_attr(el, name, where, default=None):
    text = el.get(name)
    if text is None:
        return default
    try:
        return float(text)
    except ValueError:
        raise SspError(f"{where}: {name}={text!r} is not a number") from None


def _extract_ssp(path, extract_dir):
    """Folder holding the extracted ``path`` (cached by content hash)."""
    try:
        digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    except OSError as exc:
        raise SspError(f"{path}: {exc.strerror or exc}") from None
    if extract_dir is None:
        from orchestrator.cosim.fmu_cache import cache_root
        extract_dir = cache_root() / "ssp"
    target = Path(extract_dir) / digest
    if (target / SSD_NAME).is_file():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".extract-", dir=target.parent))
    try:
        try:
            with zipfile.ZipFile(path) as z:
                for info in z.infolist():
                    p = Path(info.filename)
                    if p.is_absolute() or ".." in p.parts:
                        raise SspError(f"{path}: unsafe member name {info.filename!r}")
                if SSD_NAME not in z.namelist():
                    raise SspError(f"{path}: no {SSD_NAME} at the root of the archive")
                z.extractall(tmp)
        except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError) as exc:
            raise SspError(f"{path}: not a valid .ssp (zip) archive ({exc})") from None
        try:
            os.replace(tmp, target)
        except OSError:  # another process extracted it first
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return target


def _resolve_source(source, base, where):
    parsed = urlparse(source)
    if parsed.scheme == "file":
        return Path(unquote(parsed.path))
    if parsed.scheme and len(parsed.scheme) > 1:  # (a one-letter scheme: a Windows drive)
        raise SspError(f"{where}: source {source!r}: only relative paths and file: URIs "
                       f"are supported")
    p = Path(unquote(source))
    return p if p.is_absolute() else (base / p).resolve()


def _read_parameter_set(pset, where):
    """[(name, type, value)] of an ``ssv:ParameterSet`` element."""
    if pset.tag != _q("ssv", "ParameterSet"):
        raise SspError(f"{where}: expected ssv:ParameterSet, found <{_local(pset.tag)}>")
    params = pset.find(_q("ssv", "Parameters"))
    out = []
    for p in ([] if params is None else params):
        if p.tag != _q("ssv", "Parameter"):
            continue
        name = _attr(p, "name", where)
        tel = next((c for c in p if c.tag in {_q("ssv", t) for t in TYPES}), None)
        if tel is None:
            kinds = ", ".join(_local(c.tag) for c in p) or "none"
            raise SspError(f"{where}: parameter {name!r}: unsupported value type ({kinds}); "
                           f"expected ssv:Real, ssv:Integer, ssv:Boolean or ssv:String")
        vtype = _local(tel.tag)
        try:
            value = parse_value(vtype, _attr(tel, "value", f"{where}: parameter {name!r}"))
        except ValueError:
            raise SspError(f"{where}: parameter {name!r}: value {tel.get('value')!r} is not "
                           f"a valid {vtype}") from None
        out.append((name, vtype, value))
    return out


def _osp_annotations(el):
    anns = el.find(_q("ssd", "Annotations"))
    for a in ([] if anns is None else anns):
        if a.tag == _q("ssc", "Annotation") and a.get("type") == OSP_ANNOTATION:
            yield a


def read_document(path: str | Path, extract_dir: str | None = None) -> SspDocument:
    """Read a ``.ssp`` (extracted under ``extract_dir``, default the shimmy
    cache) or a ``.ssd``; returns an :class:`SspDocument` whose system has
    absolute FMU paths."""
    path = Path(path)
    if not path.exists():
        raise SspError(f"{path}: no such file")
    if path.is_dir():
        ssd = path / SSD_NAME
    elif zipfile.is_zipfile(path):
        ssd = _extract_ssp(path, extract_dir) / SSD_NAME
    elif path.suffix.lower() == ".ssp":
        raise SspError(f"{path}: not a valid .ssp (zip) archive")
    else:
        ssd = path
    root = _parse_xml(ssd, "SSD")
    base = ssd.parent.resolve()
    where = str(path)
    if root.tag != _q("ssd", "SystemStructureDescription"):
        raise SspError(f"{where}: the root element is <{root.tag}>, not "
                       f"ssd:SystemStructureDescription (namespace {NS['ssd']})")
    sysel = root.find(_q("ssd", "System"))
    if sysel is None:
        raise SspError(f"{where}: no ssd:System element")
    name = sysel.get("name") or root.get("name") or path.stem

    doc = SspDocument(System(name, [], []), path)
    elements = sysel.find(_q("ssd", "Elements"))
    step_hints = {}
    for el in ([] if elements is None else elements):
        doc.system.components.append(_read_component(el, base, where, doc, step_hints))
    cons = sysel.find(_q("ssd", "Connections"))
    doc.system.connections.extend(_read_connection(c, where)
                                  for c in ([] if cons is None else cons)
                                  if c.tag == _q("ssd", "Connection"))
    exp = _read_experiment(root, where)
    doc.system.experiment = exp
    for comp in doc.system.components:
        if comp.name in step_hints and exp.step > 0:
            comp.step_ratio = max(1, round(step_hints[comp.name] / exp.step))
    return doc


def _read_component(el, base, where, doc, step_hints):
    """The :class:`Component` of an ``ssd:Elements`` child; its declared
    connectors and binding types go into ``doc``, its ``osp:StepSizeHint``
    [s] into ``step_hints``."""
    kind = _local(el.tag)
    cname = el.get("name", "?")
    cwhere = f"{where}: element {cname!r}"
    if el.tag != _q("ssd", "Component"):
        raise SspError(f"{cwhere}: <{kind}> elements are not supported (only ssd:Component)")
    cname = _attr(el, "name", where)
    ctype = el.get("type", FMU_TYPE)
    if ctype != FMU_TYPE:
        raise SspError(f"{cwhere}: component type {ctype!r} is not supported "
                       f"(only {FMU_TYPE})")
    src = _resolve_source(_attr(el, "source", cwhere), base, cwhere)
    comp = Component(cname, str(src), {})
    conns = el.find(_q("ssd", "Connectors"))
    for k in ([] if conns is None else conns):
        if k.tag != _q("ssd", "Connector"):
            continue
        kname = _attr(k, "name", cwhere)
        tel = next((c for c in k if c.tag.startswith(f"{{{NS['ssc']}}}")), None)
        doc.connectors[(cname, kname)] = (k.get("kind"),
                                          None if tel is None else _local(tel.tag))
    bindings = el.find(_q("ssd", "ParameterBindings"))
    for b in ([] if bindings is None else bindings):
        if b.tag != _q("ssd", "ParameterBinding"):
            continue
        for pname, vtype, value in _read_parameter_set(*_binding_set(b, base, cwhere)):
            comp.parameters[pname] = value
            doc.binding_types[(cname, pname)] = vtype
    for a in _osp_annotations(el):
        hint = a.find(_q("osp", "StepSizeHint"))
        if hint is not None:
            step_hints[cname] = _float_attr(hint, "value", cwhere)
    return comp


def _binding_set(b, base, cwhere):
    """(ssv:ParameterSet element, where) of an ``ssd:ParameterBinding``:
    inline or from its ``source=`` file."""
    if b.get("prefix"):
        raise SspError(f"{cwhere}: ParameterBinding prefix= is not supported")
    if b.find(_q("ssd", "ParameterMapping")) is not None:
        raise SspError(f"{cwhere}: ssd:ParameterMapping is not supported")
    if b.get("source"):
        ssv = _resolve_source(b.get("source"), base, cwhere)
        if not ssv.is_file():
            raise SspError(f"{cwhere}: parameter file not found: {ssv}")
        return _parse_xml(ssv, "SSV"), f"{cwhere}: {ssv.name}"
    values = b.find(_q("ssd", "ParameterValues"))
    pset = None if values is None else values.find(_q("ssv", "ParameterSet"))
    if pset is None:
        raise SspError(f"{cwhere}: ParameterBinding has neither source= nor an "
                       f"inline ssv:ParameterSet")
    return pset, cwhere


def _read_connection(c, where):
    """The :class:`Connection` of an ``ssd:Connection`` (no transformation)."""
    a = [_attr(c, k, f"{where}: ssd:Connection")
         for k in ("startElement", "startConnector", "endElement", "endConnector")]
    con = Connection(*a)
    lt = c.find(_q("ssc", "LinearTransformation"))
    if lt is not None and (_float_attr(lt, "factor", str(con), 1.0) != 1.0
                           or _float_attr(lt, "offset", str(con), 0.0) != 0.0):
        raise SspError(f"{where}: connection {con}: ssc:LinearTransformation is not "
                       f"supported")
    if any(c.find(_q("ssc", t)) is not None
           for t in ("BooleanMappingTransformation", "IntegerMappingTransformation",
                     "EnumerationMappingTransformation")):
        raise SspError(f"{where}: connection {con}: mapping transformations are not "
                       f"supported")
    return con


def _read_experiment(root, where):
    """The :class:`Experiment` of ``ssd:DefaultExperiment`` (step from the
    ``osp:FixedStepAlgorithm`` annotation, else 1 ms)."""
    exp = Experiment()
    de = root.find(_q("ssd", "DefaultExperiment"))
    if de is not None:
        ewhere = f"{where}: ssd:DefaultExperiment"
        exp.start = _float_attr(de, "startTime", ewhere, 0.0)
        exp.stop = _float_attr(de, "stopTime", ewhere, exp.stop)
        for a in _osp_annotations(de):
            alg = a.find(_q("osp", "Algorithm"))
            fixed = None if alg is None else alg.find(_q("osp", "FixedStepAlgorithm"))
            if fixed is not None:
                exp.step = _float_attr(fixed, "baseStepSize", ewhere, exp.step)
    return exp


def read_system(path: str | Path, extract_dir: str | None = None) -> System:
    """The :class:`System` of a ``.ssp`` or ``.ssd`` file: components with
    absolute FMU paths and their parameter bindings, connections and the
    default experiment (step from libcosim's ``osp:FixedStepAlgorithm``
    annotation, else 1 ms)."""
    return read_document(path, extract_dir).system


# ---------------------------------------------------------------- validation

def _component_problems(system):
    """Problems of the components themselves, and component name -> its
    :class:`~orchestrator.cosim.model_description.ModelDescription` (None
    when its FMU is missing or unreadable, reported once)."""
    problems = []
    names = [c.name for c in system.components]
    tables = {}
    for c in system.components:
        if names.count(c.name) > 1 and c.name not in tables:
            problems.append(f"component {c.name!r}: duplicate component name")
        if not isinstance(c.step_ratio, int) or c.step_ratio < 1:
            problems.append(f"component {c.name!r}: step_ratio {c.step_ratio!r} must be an "
                            f"integer >= 1")
        src = Path(c.source)
        if not src.exists():
            problems.append(f"component {c.name!r}: FMU not found: {c.source}")
            tables[c.name] = None
            continue
        try:
            tables[c.name] = read_model_description(src)
        except ModelDescriptionError as exc:
            problems.append(f"component {c.name!r}: {exc}")
            tables[c.name] = None
    return problems, tables


def validate_system(system: System, connectors: dict | None = None,
                    binding_types: dict | None = None) -> list[str]:
    """Problems of ``system`` against its FMUs' modelDescriptions, each a
    one-line string naming the element and the connector; empty if none.

    ``connectors`` and ``binding_types`` (from :class:`SspDocument`) add the
    checks of what an SSD file declares.  A binding may set a parameter or
    an input's start value (FMI 2.0 and libcosim allow both)."""
    problems, tables = _component_problems(system)

    exp = system.experiment
    if not (math.isfinite(exp.step) and exp.step > 0):
        problems.append(f"DefaultExperiment: step {exp.step} must be > 0")
    if not (math.isfinite(exp.start) and math.isfinite(exp.stop) and exp.stop > exp.start):
        problems.append(f"DefaultExperiment: stopTime {exp.stop} must be > startTime "
                        f"{exp.start}")

    # parameter bindings
    for c in system.components:
        if tables.get(c.name) is not None:
            problems += binding_problems(c, tables[c.name], binding_types)

    # declared connectors (files only)
    for (elem, kname), (kind, ktype) in (connectors or {}).items():
        md = tables.get(elem)
        if md is None:
            continue
        at = f"connector {elem}.{kname}"
        v = md.variables.get(kname)
        if v is None:
            fmu = Path(system.component(elem).source).name
            problems.append(f"{at}: unknown variable (not in {fmu})")
            continue
        if kind != v.causality:
            problems.append(f"{at}: causality mismatch: declared kind {kind!r}, the FMU says "
                            f"{v.causality!r}")
        if ktype is None:
            problems.append(f"{at}: no type (ssc:Real, ssc:Integer, ssc:Boolean or "
                            f"ssc:String) given")
        elif ktype != v.type:
            problems.append(f"{at}: type mismatch: declared {ktype}, the FMU says {v.type}")

    # connections, and inputs that nothing sets
    found, driver = connection_problems(system, tables, connectors)
    problems += found
    problems += unset_input_problems(system, tables, driver)
    return problems


def validate_file(path: str | Path, extract_dir: str | None = None) -> list[str]:
    """:func:`validate_system` of a ``.ssp``/``.ssd`` including the checks of
    its declared connectors and binding types; raises :class:`SspError` if
    the file cannot be read."""
    doc = read_document(path, extract_dir)
    return validate_system(doc.system, doc.connectors, doc.binding_types)
