"""Native loader for our FMUs: the Linux binary that makes them load in hosts
with no Python in the process (see ``native/README.md``).

pythonfmu's ``binaries/linux64/<id>.so`` does not link libpython, so a C/C++
FMI tool fails with ``undefined symbol: _Py_NoneStruct``. At build time we
compile ``native/loader.c`` with the system C compiler into
``binaries/linux64/<id>.so`` and keep pythonfmu's binary next to it as
``binaries/linux64/<id>_pythonfmu.so``. The loader finds, loads and if needed
initializes Python, then forwards every FMI 2.0 call to pythonfmu's binary.

Baked into the loader (from the interpreter that builds the FMU): the path
and soname of its libpython, its ``sys.base_prefix`` (PYTHONHOME), and the
site-packages folders holding the modules the FMU imports (numpy, scipy).
"""

from __future__ import annotations

import hashlib
import math
import importlib.util
import os
import shlex
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import warnings
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

__all__ = ["LoaderBuild", "loader_entries", "config_header", "host_requirements", "baked_environment",
           "build_loader", "variable_table", "REQUIRED_MODULES", "INNER_SUFFIX", "NATIVE_DIR"]

NATIVE_DIR = Path(__file__).resolve().parent / "native"
PLATFORM_DIR = "binaries/linux64"
INNER_SUFFIX = "_pythonfmu.so"
REQUIRED_MODULES = ("numpy", "scipy")


def _error(msg):
    from .build import BuildError
    return BuildError(msg)


def _c_string(s: str) -> str:
    out = []
    for b in s.encode("utf-8", "surrogateescape"):
        c = chr(b)
        if c in '\\"':
            out.append("\\" + c)
        elif 32 <= b < 127 and c != "?":  # no trigraphs
            out.append(c)
        else:
            out.append("\\%03o" % b)
    return '"' + "".join(out) + '"'


def _libpython():
    """(path or "", soname) of the building interpreter's shared libpython."""
    ver = f"{sys.version_info.major}.{sys.version_info.minor}"
    cv = sysconfig.get_config_var
    soname = cv("INSTSONAME") or ""
    if ".so" not in soname:  # static build: INSTSONAME is libpythonX.Y.a
        soname = f"libpython{ver}{getattr(sys, 'abiflags', '')}.so.1.0"
    candidates = []
    try:  # the library this very process runs on is the best evidence
        with open("/proc/self/maps") as f:
            for line in f:
                p = line.split(maxsplit=5)[-1].strip()
                if os.path.basename(p).startswith(f"libpython{ver}") and ".so" in p:
                    candidates.append(p)
    except OSError:
        pass
    dirs = [cv("LIBDIR"), os.path.join(cv("LIBDIR") or "", cv("MULTIARCH") or ""), cv("LIBPL"),
            os.path.join(sys.base_prefix, "lib")]
    for d in dirs:
        for n in (soname, cv("LDLIBRARY")):
            if d and n and ".so" in n:
                candidates.append(os.path.join(d, n))
    for c in candidates:
        if os.path.isfile(c):
            return os.path.realpath(c), soname
    if not cv("Py_ENABLE_SHARED"):
        warnings.warn(f"the building Python ({sys.executable}) has no shared libpython: the FMU's "
                      f"native loader will look for {soname} on the host's library search path "
                      f"(or SHIMMY_FMU_LIBPYTHON)", stacklevel=3)
    return "", soname


def _site_dirs(modules=REQUIRED_MODULES):
    """Folders on sys.path from which the building interpreter imports ``modules``."""
    dirs = []
    for m in modules:
        spec = importlib.util.find_spec(m)
        if spec is None or not spec.origin:
            raise _error(f"native loader: module {m!r} is not importable by the building "
                         f"interpreter {sys.executable}; the FMU needs it at run time")
        d = str(Path(spec.origin).resolve().parent.parent)
        if d not in dirs:
            dirs.append(d)
    return dirs


def _stdlib_landmark():
    ver = f"{sys.version_info.major}.{sys.version_info.minor}"
    std = sysconfig.get_path("stdlib")
    try:
        rel = os.path.relpath(std, sys.base_prefix)
    except ValueError:
        rel = ".."
    if rel.startswith(".."):
        rel = f"lib/python{ver}"
    return f"{rel}/os.py"


def baked_environment() -> dict:
    """The values of the building interpreter that every loader bakes in.

    Returns
    -------
    dict
        ``executable``, ``libpython_path``, ``libpython_soname``,
        ``py_version``, ``py_full_version``, ``pythonhome`` (its
        ``sys.base_prefix``), ``stdlib_landmark``, ``site_dirs`` and
        ``required_modules``: an FMU built by another interpreter or venv
        differs in at least one of them.
    """
    lib, soname = _libpython()
    return {
        "executable": sys.executable,
        "libpython_path": lib,
        "libpython_soname": soname,
        "py_version": f"{sys.version_info.major}.{sys.version_info.minor}",
        "py_full_version": ".".join(map(str, sys.version_info[:3])),
        "pythonhome": sys.base_prefix,
        "stdlib_landmark": _stdlib_landmark(),
        "site_dirs": _site_dirs(),
        "required_modules": list(REQUIRED_MODULES),
    }


def host_requirements(model_id: str) -> dict:
    """The values baked into the loader for ``model_id`` (documentation and tests)."""
    return {"model_id": model_id, "inner_lib": model_id + INNER_SUFFIX, **baked_environment()}


def config_header(cfg: dict) -> str:
    """Text of ``shimmy_loader_config.h`` for the values ``cfg`` (see
    :func:`host_requirements`; ``cfg["guid"]``, if set, becomes ``SHIMMY_GUID``)."""
    q = _c_string
    lines = ["/* generated by fmus/framework/native_build.py: do not edit */",
             f"#define SHIMMY_MODEL_ID {q(cfg['model_id'])}",
             f"#define SHIMMY_INNER_LIB {q(cfg['inner_lib'])}",
             f"#define SHIMMY_LIBPYTHON_PATH {q(cfg['libpython_path'])}",
             f"#define SHIMMY_LIBPYTHON_SONAME {q(cfg['libpython_soname'])}",
             f"#define SHIMMY_PY_VERSION {q(cfg['py_version'])}",
             f"#define SHIMMY_PY_FULL_VERSION {q(cfg['py_full_version'])}",
             f"#define SHIMMY_PYTHONHOME {q(cfg['pythonhome'])}",
             f"#define SHIMMY_STDLIB_LANDMARK {q(cfg['stdlib_landmark'])}",
             "#define SHIMMY_SITE_DIRS " + "".join(q(d) + ", " for d in cfg["site_dirs"]),
             "#define SHIMMY_REQUIRED_MODULES "
             + "".join(q(m) + ", " for m in cfg["required_modules"])]
    if cfg.get("guid"):
        # The loader refuses an fmi2Instantiate whose GUID is not this one.
        lines.append(f"#define SHIMMY_GUID {q(cfg['guid'])}")
    if cfg.get("variables"):
        lines.append(_variables_define(cfg["variables"]))
    lines.append("")
    return "\n".join(lines)


_VARIABLE_TYPES = {"Real": "R", "Integer": "I", "Boolean": "B", "String": "S"}
_CAUSALITIES = {"parameter": "p", "calculatedParameter": "c", "input": "i", "output": "o",
                "local": "l", "independent": "x"}


def variable_table(md_xml: bytes, variables=()) -> list:
    """``[vr, type, causality, settable, name, lo, hi, lo_open, range]`` of
    every variable of a modelDescription, sorted by value reference: the
    loader checks every get/set against it before pythonfmu sees the call,
    and sets inputs itself with the range check of :meth:`.variables.Var.check`.

    Type and causality are the one-letter codes of ``loader.c``; settable:
    a parameter or input that is not constant (FMI 2.0 defaults: causality
    local, variability continuous).  ``lo``, ``hi`` [variable's unit],
    ``lo_open`` (the minimum itself is excluded) and ``range`` (the text of
    :meth:`.variables.Var.range_text`, for the error message) come from the
    :class:`.variables.Var` of the same name in ``variables``; a variable
    not there gets ``-inf, inf, 0, ""``.

    Raises
    ------
    BuildError
        A variable without a known type, or a value reference used twice.
    """
    by_name = {v.name: v for v in variables}
    table = []
    for sv in ET.fromstring(md_xml).iter("ScalarVariable"):
        kind = next((_VARIABLE_TYPES[el.tag] for el in sv if el.tag in _VARIABLE_TYPES), None)
        causality = sv.get("causality", "local")
        if kind is None or causality not in _CAUSALITIES:
            raise _error(f"native loader: variable {sv.get('name')!r} has no FMI 2.0 type "
                         f"or causality {causality!r} is unknown")
        settable = causality in ("parameter", "input") and sv.get("variability") != "constant"
        var = by_name.get(sv.get("name"))
        if var is not None and var.kind in ("Real", "Integer"):
            rng = [float(var.min), float(var.max), int(var.exclusive_min), var.range_text()]
        else:
            rng = [-math.inf, math.inf, 0, var.range_text() if var is not None else ""]
        table.append([int(sv.get("valueReference")), kind, _CAUSALITIES[causality],
                      int(settable), sv.get("name"), *rng])
    table.sort()
    vrs = [row[0] for row in table]
    if len(set(vrs)) != len(vrs):
        raise _error("native loader: a value reference is used by two variables "
                     "(aliases are not supported)")
    return table


def _c_double(x: float) -> str:
    """``x`` as an exact C99 literal (hexadecimal; HUGE_VAL for infinities)."""
    if math.isinf(x):
        return "HUGE_VAL" if x > 0 else "-HUGE_VAL"
    return x.hex()


def _variables_define(table) -> str:
    rows = "".join(f"{{{vr}u, '{kind}', '{caus}', {settable}, {_c_string(name)}, "
                   f"{_c_double(lo)}, {_c_double(hi)}, {lo_open}, {_c_string(rng)}}}, "
                   for vr, kind, caus, settable, name, lo, hi, lo_open, rng in table)
    return f"#define SHIMMY_VARIABLES {rows}"


def _compiler():
    cc = os.environ.get("CC")
    if cc:
        return shlex.split(cc)
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return [path]
    raise _error("native loader: no C compiler found (looked for $CC, cc, gcc, clang). Install "
                 "one (e.g. apt-get install gcc) or build with native_loader=False (the FMU will "
                 "then only load in hosts that already have Python in the process)")


def _fmi_headers():
    try:
        import fmpy
    except ImportError as exc:
        raise _error("native loader: fmpy (build-time dependency, for the FMI 2.0 headers) "
                     "is not installed") from exc
    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi2Functions.h").is_file():
        raise _error(f"native loader: FMI 2.0 headers not found in {d}")
    return d


def build_loader(model_id: str, out: Path, cfg: dict | None = None) -> Path:
    """Compile the loader for ``model_id`` into ``out`` (a .so path)."""
    if not sys.platform.startswith("linux"):
        raise _error(f"native loader: only built on Linux (this is {sys.platform})")
    cfg = cfg or host_requirements(model_id)
    out = Path(out)
    with tempfile.TemporaryDirectory(prefix="shimmy_loader_") as td:
        (Path(td) / "shimmy_loader_config.h").write_text(config_header(cfg))
        cmd = [*_compiler(), "-shared", "-fPIC", "-O2", "-std=gnu11", "-Wall",
               "-fvisibility=hidden", "-pthread", "-I", td, "-I", str(_fmi_headers()),
               str(NATIVE_DIR / "loader.c"), "-o", str(out), "-ldl",
               "-lm", "-ffp-contract=off",  # the LTI sums in the order written
               "-Wl,-z,nodelete"]  # it may own a live thread: never unmapped
        try:
            res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        except OSError as exc:
            raise _error(f"native loader: cannot run the C compiler {cmd[0]}: {exc}") from exc
        if res.returncode != 0:
            raise _error(f"native loader: compiling {NATIVE_DIR / 'loader.c'} failed "
                         f"({shlex.join(cmd)}):\n{res.stderr.strip()}")
    return out


def _module_versions(modules=REQUIRED_MODULES):
    out = []
    for m in modules:
        try:
            from importlib.metadata import version
            out.append(f"{m} {version(m)}")
        except Exception:  # noqa: BLE001 - a version is only informative
            out.append(m)
    return ", ".join(out)


def _requirements_text(cfg: dict) -> str:
    mods = ", ".join(cfg["required_modules"])
    return (
        f"Host requirements of {cfg['model_id']}.fmu on Linux (binaries/linux64), "
        f"built with Python {cfg['py_full_version']} and {_module_versions()}\n\n"
        f"Hosts with Python in the process (fmpy, libcosimpy): their interpreter is used; "
        f"it must import {mods}.\n\n"
        f"Hosts without Python (C/C++ FMI tools), nothing to set on the build machine:\n"
        f"- a shared libpython {cfg['py_version']}, the first that loads of: "
        f"$SHIMMY_FMU_LIBPYTHON (path or soname; if set, the only one tried), "
        f"{cfg['libpython_path'] or '(none baked)'}, "
        f"{cfg['libpython_soname']} on the library search path;\n"
        f"- its standard library: $PYTHONHOME, else {cfg['pythonhome']} for the baked "
        f"library, else the library's compiled-in prefix;\n"
        f"- {mods} importable: $PYTHONPATH, $SHIMMY_FMU_PYTHONPATH, the build's "
        f"{', '.join(cfg['site_dirs'])} (Python {cfg['py_version']} only), then that "
        f"Python's own site-packages.\n"
        f"SHIMMY_FMU_VERBOSE=1 makes the loader report what it used on stderr. Details: "
        f"fmus/framework/native/README.md in the shimmy-cosim sources.\n")


def _model_identifier(md_xml: bytes, fallback: str) -> str:
    cs = ET.fromstring(md_xml).find("CoSimulation")
    return cs.get("modelIdentifier") if cs is not None and cs.get("modelIdentifier") else fallback


class LoaderBuild:
    """The loader installed into one pythonfmu FMU, in two steps.

    The FMU's GUID is a hash of its content, baked paths included, and the
    loader needs the GUID compiled in: so first everything except the
    loader binary (:attr:`files`, :meth:`identity`), then :meth:`compile`.

    Parameters
    ----------
    raw_fmu : path-like
        The FMU as pythonfmu wrote it.
    model : str
        Model name (fallback for the modelIdentifier).
    variables : sequence of Var, optional
        The FMU's variable table: ranges the loader checks itself.

    Raises
    ------
    BuildError
        The FMU has no pythonfmu Linux binary.
    """

    def __init__(self, raw_fmu, model, variables=()):
        raw_fmu = Path(raw_fmu)
        with zipfile.ZipFile(raw_fmu) as z:
            md = z.read("modelDescription.xml")
            model_id = _model_identifier(md, model)
            self.arc = f"{PLATFORM_DIR}/{model_id}.so"
            try:
                original = z.read(self.arc)
            except KeyError as exc:
                raise _error(f"native loader: {raw_fmu.name} has no {self.arc}") from exc
        if b"PyGILState_Ensure" not in original:
            raise _error(f"native loader: {self.arc} in {raw_fmu.name} is not pythonfmu's binary")
        self.model_id = model_id
        self.cfg = host_requirements(model_id)
        self.cfg["variables"] = variable_table(md, variables)
        #: zip entries added next to the loader (name -> bytes)
        self.files = {f"{PLATFORM_DIR}/{self.cfg['inner_lib']}": original,
                      "documentation/host_requirements.txt":
                          _requirements_text(self.cfg).encode()}
        #: zip entries the loader replaces (its own binary)
        self.compiled = (self.arc,)
        #: zip entries to drop
        self.remove = ()

    def identity(self) -> dict:
        """What determines the loader binary: its source and the baked values."""
        return {"loader_c": hashlib.sha256((NATIVE_DIR / "loader.c").read_bytes()).hexdigest(),
                "config": self.cfg}

    def compile(self, guid: str) -> dict:
        """Compile the loader with ``guid`` baked in; returns ``{arc: bytes}``."""
        cfg = dict(self.cfg, guid=guid)
        with tempfile.TemporaryDirectory(prefix="shimmy_loader_") as td:
            so = build_loader(self.model_id, Path(td) / f"{self.model_id}.so", cfg)
            return {self.arc: so.read_bytes()}


def loader_entries(raw_fmu, model, guid=None):
    """Zip changes that install the loader in the pythonfmu FMU ``raw_fmu``.

    Returns ``(replace, add, remove)``: entries to replace, to add and to
    drop. ``guid``: the GUID the loader accepts (None: any).
    """
    lb = LoaderBuild(raw_fmu, model)
    return lb.compile(guid), dict(lb.files), lb.remove
