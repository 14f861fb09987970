"""Subcommands of the ``shimmy`` command line.

Each module ``orchestrator/commands/<name>.py`` listed in
:data:`orchestrator.cli.COMMANDS` (only ``orchestrator.cli`` and the
commands themselves import this package) exposes ``register(subparsers)``: it adds
its parser with ``subparsers.add_parser(name, ...)`` and sets
``func=<callable(args) -> int | None>`` with ``set_defaults``.

Conventions shared by every command (helpers below):

- ``--vehicle FILE.toml`` (:func:`add_vehicle_option`; default: the shipped
  data set) and ``--json`` (:func:`add_json_option`, output with
  :func:`print_json`).
- User errors raise :class:`CliError`, ``VehicleError`` or ``MultibodyError``
  with a one-line message naming the file, key, value and allowed range;
  ``shimmy`` prints it on stderr and exits with status 2.  Every module
  exports a tuple ``ERRORS`` of its own exception types handled that way
  (``()`` if none).
- Checks before work: :func:`check_out_dir` (``--out``),
  :func:`check_steps` (number of steps and recorded memory against
  :data:`MAX_STEPS` and :data:`MAX_RECORD_BYTES`), :func:`check_fmu_ranges`
  (a value the command passes to an FMU against that FMU's own min/max in
  its modelDescription).  Every command runs them before its first
  simulation, so a bad value never throws finished work away.
- :class:`ShortArgumentParser`: an argparse error is one line naming the
  command, ending in "see shimmy COMMAND --help".
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

from orchestrator.cosim.files import jsonable

__all__ = ["COMMANDS", "COMMAND_HELP", "CliError", "ShortArgumentParser", "MAX_STEPS", "MAX_RECORD_BYTES",
           "MAX_SPEED_KMH",
           "check_out_dir", "check_steps", "user_path", "check_fmu_ranges", "fmu_range",
           "add_vehicle_option", "add_json_option", "load_vehicle_arg",
           "print_json", "positive_int", "nonnegative_int", "jsonable", "number",
           "fmu_paths_arg"]


class CliError(Exception):
    """A user error on the command line (bad option value, existing file...)."""


#: Highest vehicle speed [km/h] a command accepts: the tire model (linear
#: slip, rigid-ring-free) and the road spectrum are meaningless far beyond
#: road-vehicle speeds.
MAX_SPEED_KMH = 400.0

#: Most communication steps of one simulation: beyond it a run takes days
#: (about 1e4 steps/s) and its arrays no longer fit in memory.
MAX_STEPS = 10 ** 8

#: Most memory [bytes] of the recorded outputs of one simulation (float64
#: rows x columns), 4 GB: what a workstation holds next to the FMUs.
MAX_RECORD_BYTES = 4 * 10 ** 9


#: Subcommand -> (module under orchestrator.commands, one-line help), in
#: ``--help`` order: the one place a command's help line is written, so
#: that ``shimmy --help`` lists the commands without importing them.
COMMANDS = {
    "run": ("run", 'the main job: co-simulate a shimmy case, summary + CSV + PNGs'),
    "vehicle": ("vehicle", 'write or check a vehicle data set (TOML)'),
    "modes": ("modes", 'modal analysis: frequencies, damping, labels, mode-shape PNGs'),
    "spmd": ("spmd", 'K&C (SPMD rig) analysis: bump steer, camber, caster, KPI, scrub, trail, '
                     'track change, wheel rate, compliance steer'),
    "calibrate": ("calibrate", 'fit estimated stiffnesses to target natural frequencies'),
    "build-fmus": ("build_fmus", 'build Suspension.fmu, Tire.fmu, Road.fmu, Steering.fmu and '
                                 'Excitation.fmu'),
    "export-ssp": ("export_ssp", 'write the shimmy system as a self-contained .ssp'),
    "validate": ("validate", 'check an .ssp/.ssd system without running it'),
    "transfer": ("transfer", 'transfer paths: wheel longitudinal force -> steering torque (peak '
                             'table, Bode PNG)'),
    "stability": ("stability", 'stability map: modal frequency and damping vs speed, self-'
                               'excited (negative-damping) modes flagged'),
    "taguchi": ("taguchi", 'Taguchi L27 study of 13 suspension factors: ANOVA, optimum, co-'
                           'simulated confirmation, mode split'),
    "runup": ("runup", 'run-up 40-140 km/h with unbalance masses: Campbell, order tracking'),
    "report": ("report", 'one self-contained HTML report: vehicle, K&C, modes, transfer paths, '
                         'stability, run-up, Taguchi'),
}
#: Subcommand -> its one-line help.
COMMAND_HELP = {name: help_ for name, (_, help_) in COMMANDS.items()}


class ShortArgumentParser(argparse.ArgumentParser):
    """An :class:`argparse.ArgumentParser` whose errors are one line on
    stderr, ``PROG COMMAND: error: MESSAGE; see PROG COMMAND --help``, exit
    status 2 (instead of the usage block).  Subparsers created by
    ``add_subparsers`` are of the same class, and remember their own
    ``prog`` so that an unknown option (reported by the top-level parser)
    still names the command."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.set_defaults(_short_prog=self.prog)

    def parse_args(self, args=None, namespace=None):
        ns, extras = self.parse_known_args(args, namespace)
        if extras:
            prog = getattr(ns, "_short_prog", None) or self.prog
            self._fail(prog, "unrecognized arguments: " + " ".join(extras))
        return ns

    def error(self, message):
        self._fail(self.prog, message)

    def _fail(self, prog, message):
        message = " ".join(str(message).split())
        self.exit(2, f"{prog}: error: {message}; see {prog} --help\n")


def user_path(message: str, extract_dir, archive) -> str:
    """``message`` with the paths under the temporary ``extract_dir`` of an
    unpacked ``archive`` (``extract_dir/<digest>/SystemStructure.ssd``)
    written as the user's file, ``archive!SystemStructure.ssd``."""
    import re

    pattern = re.escape(str(extract_dir).rstrip(os.sep)) + re.escape(os.sep) + r"[^" + \
        re.escape(os.sep) + r"\s]+" + re.escape(os.sep)
    return re.sub(pattern, lambda _m: f"{archive}!", str(message))


def check_out_dir(path, option: str = "--out") -> None:
    """Refuse an output folder that exists as something else than a folder
    (before any work, not after it); :class:`CliError`."""
    if path is not None and os.path.lexists(path) and not os.path.isdir(path):
        raise CliError(f"{option} {path}: exists and is not a directory")


def check_steps(stop: float, step: float, columns: int, what: str = "--stop-time",
                step_what: str = "--step", start: float = 0.0) -> int:
    """The number of communication steps of ``start .. stop`` at ``step``
    [s], refused (:class:`CliError` naming ``what`` and ``step_what``) when
    it exceeds :data:`MAX_STEPS` or when ``columns`` recorded float64
    outputs would exceed :data:`MAX_RECORD_BYTES`; returns the number of
    steps (rounded up)."""
    span = float(stop) - float(start)
    n = span / float(step)  # a float: 1e308 / 1e-3 is inf, not an OverflowError
    if not math.isfinite(n) or n > MAX_STEPS:
        raise CliError(f"{what} {stop:g} at {step_what} {step:g} is {n:.3g} steps: allowed "
                       f"at most {MAX_STEPS:.0e} steps")
    mem = (n + 1.0) * max(int(columns), 1) * 8.0
    if mem > MAX_RECORD_BYTES:
        limit = int(MAX_RECORD_BYTES / (8.0 * max(int(columns), 1)))
        raise CliError(f"{what} {stop:g} at {step_what} {step:g} is {n:.3g} steps of "
                       f"{columns} outputs, {mem / 1e9:.3g} GB of memory: allowed at most "
                       f"{MAX_RECORD_BYTES / 1e9:g} GB ({limit:.3g} steps)")
    return int(math.ceil(n - 1e-9))


def fmu_range(fmu: str | os.PathLike, variable: str) -> tuple[float, float]:
    """``(min, max)`` of a variable of an FMU, from its modelDescription
    (``-inf``/``inf`` where it declares none, or has no such variable);
    an unreadable FMU is a :class:`CliError`."""
    from orchestrator.cosim.model_description import (
        ModelDescriptionError,
        read_model_description,
    )

    try:
        md = read_model_description(fmu)
    except ModelDescriptionError as exc:
        raise CliError(str(exc)) from None
    v = md.variables.get(variable)
    lo = -math.inf if v is None or v.min is None else float(v.min)
    hi = math.inf if v is None or v.max is None else float(v.max)
    return lo, hi


def check_fmu_ranges(fmu: str | os.PathLike,
                     values: dict[str, tuple[str, float, float, str]]) -> None:
    """Check values the command passes to an FMU against the ``min``/``max``
    of that FMU's own variables (its modelDescription, :func:`fmu_range`).

    Parameters
    ----------
    fmu : path
        The FMU (or extracted FMU folder).
    values : dict
        Variable name -> ``(option, option value, scale, unit)``: the option
        that sets it, its value in the option's unit, the factor from the
        option's unit to the variable's (e.g. 1/3.6 from km/h to m/s) and
        the option's unit (for the message).

    Raises
    ------
    CliError
        Naming the option, its value and the allowed range in the option's
        unit, and the FMU variable that sets it.
    """
    name = os.path.basename(str(fmu))
    for var, (option, value, scale, unit) in values.items():
        lo, hi = fmu_range(fmu, var)
        if not (lo <= float(value) * scale <= hi):
            raise CliError(f"{option} {value:g} is out of range: allowed {lo / scale:g} .. "
                           f"{hi / scale:g} {unit} ({name} {var})")


def add_vehicle_option(parser):
    parser.add_argument(
        "--vehicle", metavar="FILE.toml", default=None,
        help="vehicle data set (default: the shipped BMW E90 front data set; "
             "start your own with `shimmy vehicle dump FILE.toml`)")
    return parser


def add_json_option(parser):
    parser.add_argument("--json", action="store_true",
                        help="print machine-readable JSON on stdout instead of a table")
    return parser


def load_vehicle_arg(args):
    """The validated data set named by ``args.vehicle`` (None: shipped)."""
    from fmus.suspension.vehicle import load_vehicle

    path = getattr(args, "vehicle", None)
    try:
        return load_vehicle(path)
    except UnicodeDecodeError as exc:
        # tomllib decodes the bytes itself: name the file, not the codec
        raise CliError(f"--vehicle {path}: not UTF-8 text (byte {exc.start}: {exc.reason}); "
                       "a TOML file must be UTF-8") from None


def _int_type(minimum):
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{value} is out of range: allowed >= {minimum}")
        return value
    parse.__name__ = "integer"
    return parse


positive_int = _int_type(1)
nonnegative_int = _int_type(0)


def print_json(obj, file=None):
    json.dump(jsonable(obj), file or sys.stdout, indent=2, allow_nan=False)
    (file or sys.stdout).write("\n")


def number(option, low=None, low_open=False, high=None, unit=""):
    """argparse type: a finite float in range; the error names the range
    (argparse adds the option name) and ``unit``."""
    def parse(text):
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        rng = []
        if low is not None:
            rng.append(f"{'>' if low_open else '>='} {low:g}")
        if high is not None:
            rng.append(f"<= {high:g}")
        allowed = ("allowed finite" + (", " + " and ".join(rng) if rng else "")
                   + (f" {unit}" if unit else ""))
        if not math.isfinite(x) or (low is not None and (x <= low if low_open else x < low)) \
                or (high is not None and x > high):
            raise argparse.ArgumentTypeError(f"{text} is out of range: {allowed}")
        return x
    parse.__name__ = option
    return parse


def fmu_paths_arg(args, quiet=False):
    """Model -> FMU path from ``--fmu-dir`` (pre-built FMUs) or the cache;
    a bad folder is a :class:`CliError`."""
    from orchestrator.cosim.fmu_cache import FmuDirError, fmu_paths

    log = None if quiet else (lambda msg: print(f"shimmy: {msg}", file=sys.stderr))
    from orchestrator.cosim.model_description import (
        ModelDescriptionError,
        read_model_description,
    )

    try:
        paths = fmu_paths(getattr(args, "fmu_dir", None), log=log)
    except FmuDirError as exc:
        raise CliError(str(exc)) from None
    for path in paths.values():
        try:
            read_model_description(path)  # a truncated archive fails here, not mid-run
        except ModelDescriptionError as exc:
            raise CliError(f"{exc}; not an FMU (truncated or corrupt zip archive?)") from None
    return paths
