"""Subcommands of the ``shimmy`` command line.

Each module ``orchestrator/commands/<name>.py`` listed in
:data:`orchestrator.cli.COMMANDS` exposes ``register(subparsers)``: it adds
its parser with ``subparsers.add_parser(name, ...)`` and sets
``func=<callable(args) -> int | None>`` with ``set_defaults``.

Conventions shared by every command (helpers below):

- ``--vehicle FILE.toml`` (:func:`add_vehicle_option`; default: the shipped
  data set) and ``--json`` (:func:`add_json_option`, output with
  :func:`print_json`).
- User errors raise :class:`CliError`, ``VehicleError`` or ``MultibodyError``
  with a one-line message naming the file, key, value and allowed range;
  ``shimmy`` prints it on stderr and exits with status 2.  A module may add
  its own exception types to the ones handled that way by exporting a tuple
  ``ERRORS``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

__all__ = ["CliError", "add_vehicle_option", "add_json_option", "load_vehicle_arg",
           "print_json", "positive_int", "nonnegative_int", "jsonable"]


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


def jsonable(x):
    """Plain JSON types (numpy scalars/arrays -> floats/lists, NaN/inf -> None)."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if hasattr(x, "tolist"):
        return jsonable(x.tolist())
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    return x


def print_json(obj, file=None):
    json.dump(jsonable(obj), file or sys.stdout, indent=2, allow_nan=False)
    (file or sys.stdout).write("\n")
