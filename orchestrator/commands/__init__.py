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
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from orchestrator.cosim.files import jsonable

__all__ = ["CliError", "add_vehicle_option", "add_json_option", "load_vehicle_arg",
           "print_json", "positive_int", "nonnegative_int", "jsonable", "number",
           "fmu_paths_arg"]


class CliError(Exception):
    """A user error on the command line (bad option value, existing file...)."""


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

    return load_vehicle(getattr(args, "vehicle", None))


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


def number(option, low=None, low_open=False, high=None):
    """argparse type: a finite float in range; the error names the range
    (argparse adds the option name)."""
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
        allowed = "allowed finite" + (", " + " and ".join(rng) if rng else "")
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
    try:
        return fmu_paths(getattr(args, "fmu_dir", None), log=log)
    except FmuDirError as exc:
        raise CliError(str(exc)) from None
