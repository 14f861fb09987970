"""The result of a co-simulation run and its files.

:class:`Result` holds the recorded outputs (``time``, one column per
``instance.variable``), whether the run completed, the :class:`Failure`
that stopped it early, and the run information that becomes
``summary.json``.  :func:`write_csv` writes the FMI cross-check CSV form
(first column ``"time"``, then ``"instance.variable"``, ``%.17g``:
round-trip exact); both files are written atomically (temporary file +
``os.replace``).

A long run need not hold its table in memory: the master can stream the
rows into a :class:`CsvSpool` (the same CSV, block by block, in a temporary
folder) and keep in memory only the columns its caller names.  Such a
:class:`Result` has ``data`` for those columns (``kept``) and the whole table
in ``csv_file``; :meth:`Result.write` links (or, across file systems,
copies) that file into place atomically instead of formatting the table
again, so the published CSV is byte-identical to what :func:`write_csv`
writes for the same rows.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
import weakref
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from orchestrator.cosim.files import atomic_write, atomic_write_text, jsonable

__all__ = ["Failure", "Divergence", "Interruption", "Result", "CsvSpool", "write_csv"]


@dataclass
class Failure:
    """Why a run stopped early."""

    component: str
    time: float
    function: str
    status: str
    message: str
    log: list = field(default_factory=list)

    def __str__(self):
        text = f"{self.component} failed in {self.function} at t = {self.time:.9g} s " \
               f"(status {self.status})"
        if self.message:
            text += f": {self.message}"
        return text

    def as_dict(self) -> dict:
        return {"component": self.component, "time": self.time, "function": self.function,
                "status": self.status, "message": self.message, "log": list(self.log)}


@dataclass
class Divergence(Failure):
    """The run stopped because a watched output grew without bound (see
    the master's "Divergence"): no FMU call failed.

    Attributes
    ----------
    variable : str
        ``instance.variable`` that tripped the check.
    value : float
        Its largest magnitude in the last window [unit of the variable].
    hint : str
        What to try instead (a smaller step, the other algorithm).
    """

    variable: str = ""
    value: float = 0.0
    hint: str = ""

    def __str__(self):
        text = (f"diverged at t = {self.time:.9g} s (variable {self.variable}, "
                f"value {self.value:.6g})")
        return f"{text}: {self.hint}" if self.hint else text

    def as_dict(self) -> dict:
        d = super().as_dict()
        value = self.value if math.isfinite(self.value) else repr(self.value)
        d.update({"kind": "diverged", "variable": self.variable, "value": value,
                  "hint": self.hint})
        return d


@dataclass
class Interruption(Failure):
    """The run was stopped by a signal (SIGINT, SIGTERM) between two steps;
    every FMU was terminated normally.

    Attributes
    ----------
    signal : int
        The signal number; a command line exits with ``128 + signal``.
    """

    signal: int = 2

    def __str__(self):
        return f"interrupted at t = {self.time:.9g} s"

    def as_dict(self) -> dict:
        d = super().as_dict()
        d.update({"kind": "interrupted", "signal": self.signal})
        return d


@dataclass
class Result:
    """Recorded outputs of a run.

    Attributes
    ----------
    time : ndarray
        Recorded times [s].
    columns : list of str
        ``instance.variable`` of each recorded output (the CSV's columns).
    data : ndarray, shape (len(time), len(kept or columns))
        The recorded outputs held in memory [their units]: every column, or
        only those of ``kept``.
    complete : bool
        False when the run stopped early (see ``failure``).
    failure : Failure or None
    info : dict
        Scheme, step, order, wall time, ... (the content of summary.json).
    kept : list of str, optional
        The columns of ``data`` when it does not hold all of ``columns``
        (None: it does).
    csv_file : str, optional
        The whole table in CSV form (a streamed recording); its folder is
        removed when the Result is garbage collected or :meth:`discard`
        is called.
    """

    time: np.ndarray
    columns: list
    data: np.ndarray
    complete: bool
    failure: Failure | None
    info: dict
    kept: list | None = None
    csv_file: str | None = None

    def __post_init__(self):
        self._cleanup = None
        if self.csv_file is not None:
            self._cleanup = weakref.finalize(self, shutil.rmtree,
                                             os.path.dirname(self.csv_file), True)

    def __getitem__(self, name: str) -> np.ndarray:
        held = self.columns if self.kept is None else self.kept
        if name in held:
            return self.data[:, held.index(name)]
        if name not in self.columns or self.csv_file is None:
            raise ValueError(f"{name!r} is not a recorded output")
        return read_csv_columns(self.csv_file, self.columns, [name])[:, 0]

    @property
    def values(self) -> dict:
        """``instance.variable`` -> recorded array (columns not held in
        memory are read from ``csv_file``)."""
        if self.kept is None:
            return {c: self.data[:, j] for j, c in enumerate(self.columns)}
        rest = [c for c in self.columns if c not in self.kept]
        table = read_csv_columns(self.csv_file, self.columns, rest) if rest else None
        return {c: self[c] if c in self.kept else table[:, rest.index(c)]
                for c in self.columns}

    def discard(self) -> None:
        """Remove ``csv_file`` and its folder now (after the last
        :meth:`write`; otherwise it goes with the Result)."""
        if self._cleanup is not None:
            self._cleanup()

    @property
    def exit_status(self) -> int:
        """The exit status of a command that ran it: 0 complete, ``128 +
        signal`` when interrupted (130 SIGINT, 143 SIGTERM), else 1."""
        if self.complete:
            return 0
        if isinstance(self.failure, Interruption):
            return 128 + int(self.failure.signal)
        return 1

    def summary(self, extra: dict | None = None) -> dict:
        s = dict(self.info)
        s.update({"complete": self.complete,
                  "failure": self.failure.as_dict() if self.failure else None,
                  "rows": int(len(self.time)), "columns": list(self.columns),
                  "end_time": float(self.time[-1]) if len(self.time) else None})
        if extra:
            s.update(extra)
        return s

    def write(self, out_dir, extra: dict | None = None, csv_name: str = "results.csv",
              summary_name: str = "summary.json", final_dir=None) -> dict:
        """Write the CSV and ``summary.json`` into ``out_dir`` (atomically);
        returns ``{"csv": path, "summary": path}``.  ``final_dir``: the
        folder the files will be published in (a
        :class:`~orchestrator.cosim.resultset.ResultSet` writes into a
        temporary folder): the paths named in the summary and returned are
        there (default ``out_dir``).  A streamed table (``csv_file``) is
        linked or copied, not formatted again."""
        out_dir = Path(out_dir)
        final = out_dir if final_dir is None else Path(final_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        if self.csv_file is not None:
            publish_file(self.csv_file, out_dir / csv_name)
        else:
            write_csv(out_dir / csv_name, self.time, self.columns, self.data)
        summ = self.summary(extra)
        summ["csv"] = str(final / csv_name)
        atomic_write_text(out_dir / summary_name,
                          json.dumps(jsonable(summ), indent=2, allow_nan=False) + "\n")
        return {"csv": str(final / csv_name), "summary": str(final / summary_name)}


class CsvSpool:
    """A CSV table written block by block while a run records it.

    The file ``results.csv`` is created in a new temporary folder (in
    ``folder``, default the system's temporary folder) with the header of
    :func:`write_csv`; :meth:`append` adds rows in its number format, so the
    finished file equals ``write_csv`` of all the rows byte for byte.  The
    folder belongs to the caller (a :class:`Result` removes it).

    Parameters
    ----------
    columns : list of str
        ``instance.variable`` of each column after ``time``.
    folder : str, optional
        Where the temporary folder is made; on the result folder's file
        system :meth:`Result.write` links the file instead of copying it.
    """

    def __init__(self, columns: list, folder: str | os.PathLike | None = None):
        if folder is not None:
            os.makedirs(folder, exist_ok=True)
        self.dir = tempfile.mkdtemp(prefix=".shimmy-rows-", dir=folder)
        self.path = os.path.join(self.dir, "results.csv")
        self.n_columns = len(columns)
        # os.open applies the umask to 0o644 (mkstemp would give 0o600)
        fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._fh = os.fdopen(fd, "w", encoding="utf-8", newline="")
        self._fh.write(_csv_header(columns) + "\n")

    def append(self, t: np.ndarray, data: np.ndarray) -> None:
        """Add the rows ``t`` [s], ``data`` (shape ``(len(t), n_columns)``)."""
        if len(t):
            self._fh.write(_csv_rows(t, self.n_columns, data))

    def close(self) -> str:
        """Flush and close the file; returns its path."""
        if not self._fh.closed:
            self._fh.close()
        return self.path

    def remove(self) -> None:
        """Close and remove the file and its folder (a run that keeps no
        result)."""
        self.close()
        shutil.rmtree(self.dir, ignore_errors=True)


def publish_file(src: str | os.PathLike, path: str | os.PathLike) -> str:
    """Put a finished file ``src`` at ``path`` atomically (temporary name +
    ``os.replace``): a hard link on the same file system, else a copy;
    ``src`` stays."""
    def put(tmp):
        os.unlink(tmp)  # atomic_write made it; link needs a free name
        try:
            os.link(src, tmp)
        except OSError:  # another file system, or links not supported
            shutil.copyfile(src, tmp)
    return atomic_write(path, put)


def read_csv_columns(path: str | os.PathLike, columns: list, names: list) -> np.ndarray:
    """The columns ``names`` of a CSV written by :func:`write_csv` (or a
    :class:`CsvSpool`) with columns ``columns``; shape ``(rows, len(names))``."""
    use = [1 + columns.index(n) for n in names]
    return np.loadtxt(path, delimiter=",", skiprows=1, usecols=use, ndmin=2)


def _csv_header(columns: list) -> str:
    return ",".join(['"time"'] + [f'"{c}"' for c in columns])


def _csv_rows(t, n_columns: int, data) -> str:
    """The lines of the rows, each ended by a newline (``%.17g``)."""
    fmt = ",".join(["%.17g"] * (1 + n_columns)) + "\n"
    table = np.column_stack([np.asarray(t, float),
                             np.asarray(data, float).reshape(len(t), n_columns)])
    return "".join([fmt % tuple(row) for row in table.tolist()])


def write_csv(path, t, columns: list, data):
    """CSV in the FMI cross-check form: ``"time","inst.var",...`` then one
    row per time, ``%.17g`` (round-trip exact); written atomically."""
    return atomic_write_text(path, _csv_header(columns) + "\n"
                             + _csv_rows(t, len(columns), data))
