"""``shimmy``: the command line of shimmy-cosim.

Subcommands live in ``orchestrator/commands/<name>.py``; each module exposes
``register(subparsers)`` (see :mod:`orchestrator.commands`).  User errors
(invalid vehicle data, a model that cannot be built, a bad option value)
print one line on stderr and exit with status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from fmus.suspension.multibody import MultibodyError
from fmus.suspension.vehicle import VehicleError
from orchestrator.commands import CliError

__all__ = ["COMMANDS", "build_parser", "main"]

#: Command modules under ``orchestrator.commands``, in --help order.
COMMANDS = ("run", "vehicle", "modes", "spmd", "calibrate", "build_fmus", "export_ssp",
            "validate", "transfer", "stability", "taguchi", "runup", "report")

#: Exception types reported as a one-line user error (exit status 2).
USER_ERRORS = (VehicleError, MultibodyError, CliError)

PROG = "shimmy"
DESCRIPTION = """\
FMI co-simulation kit for steering shimmy: a 48-coordinate linear
elasto-kinematic McPherson front suspension (K&C, modes, state space).
Every command takes --vehicle FILE.toml (default: the shipped data set)."""
EPILOG = """\
examples:
  shimmy modes                          modal table of the shipped vehicle, PNGs in out/modes
  shimmy modes --json                   the same as JSON
  shimmy vehicle dump my_car.toml       start your own data set from the default
  shimmy vehicle check my_car.toml      validate it
  shimmy modes --vehicle my_car.toml --condition rolling

Run `shimmy COMMAND --help` for the options of a command."""


def _load_commands():
    """Imported command modules; a module not written yet is skipped."""
    modules = []
    for name in COMMANDS:
        full = f"{__package__ or 'orchestrator'}.commands.{name}"
        try:
            modules.append(importlib.import_module(full))
        except ModuleNotFoundError as exc:
            if exc.name != full:  # a missing dependency inside it is a real error
                raise
    return modules


def build_parser():
    """The argument parser and the user-error exception types."""
    parser = argparse.ArgumentParser(
        prog=PROG, description=DESCRIPTION, epilog=EPILOG,
        formatter_class=lambda prog: argparse.RawDescriptionHelpFormatter(
            prog, max_help_position=30))
    try:
        from importlib.metadata import version
        ver = version("shimmy-cosim")
    except Exception:  # noqa: BLE001 - not installed: running from a source tree
        ver = "unknown"
    parser.add_argument("--version", action="version", version=f"%(prog)s {ver}")
    sub = parser.add_subparsers(title="commands", dest="command", metavar="COMMAND")
    errors = list(USER_ERRORS)
    for mod in _load_commands():
        mod.register(sub)
        errors += list(getattr(mod, "ERRORS", ()))
    return parser, tuple(errors)


def main(argv=None):
    """Entry point of the ``shimmy`` console script; returns the exit status."""
    parser, errors = build_parser()
    args = parser.parse_args(argv)  # bad options: argparse prints usage, exits 2
    func = getattr(args, "func", None)
    if func is None:
        # no command (or a command group without its subcommand)
        (getattr(args, "_parser", None) or parser).print_help(sys.stderr)
        return 2
    try:
        status = func(args)
        sys.stdout.flush()
    except errors as exc:
        print(f"{PROG}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except OSError as exc:  # cannot write an output file, ...
        if isinstance(exc, BrokenPipeError):
            _silence_stdout()
            return 1
        where = f" {exc.filename!r}" if getattr(exc, "filename", None) else ""
        print(f"{PROG}: error:{where} {exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    return 0 if status is None else int(status)


def _one_line(exc):
    return " ".join(str(exc).split()) or type(exc).__name__


def _silence_stdout():
    import os
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


if __name__ == "__main__":
    sys.exit(main())
