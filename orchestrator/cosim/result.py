"""The result of a co-simulation run and its files.

:class:`Result` holds the recorded outputs (``time``, one column per
``instance.variable``), whether the run completed, the :class:`Failure`
that stopped it early, and the run information that becomes
``summary.json``.  :func:`write_csv` writes the FMI cross-check CSV form
(first column ``"time"``, then ``"instance.variable"``, ``%.17g``:
round-trip exact); both files are written atomically (temporary file +
``os.replace``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from orchestrator.cosim.files import atomic_write_text, jsonable

__all__ = ["Failure", "Divergence", "Interruption", "Result", "write_csv"]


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
        ``instance.variable`` of each recorded output.
    data : ndarray, shape (len(time), len(columns))
    complete : bool
        False when the run stopped early (see ``failure``).
    failure : Failure or None
    info : dict
        Scheme, step, order, wall time, ... (the content of summary.json).
    """

    time: np.ndarray
    columns: list
    data: np.ndarray
    complete: bool
    failure: Failure | None
    info: dict

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]

    @property
    def values(self) -> dict:
        """``instance.variable`` -> recorded array."""
        return {c: self.data[:, j] for j, c in enumerate(self.columns)}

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
        there (default ``out_dir``)."""
        out_dir = Path(out_dir)
        final = out_dir if final_dir is None else Path(final_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        write_csv(out_dir / csv_name, self.time, self.columns, self.data)
        summ = self.summary(extra)
        summ["csv"] = str(final / csv_name)
        atomic_write_text(out_dir / summary_name,
                          json.dumps(jsonable(summ), indent=2, allow_nan=False) + "\n")
        return {"csv": str(final / csv_name), "summary": str(final / summary_name)}


def write_csv(path, t, columns: list, data):
    """CSV in the FMI cross-check form: ``"time","inst.var",...`` then one
    row per time, ``%.17g`` (round-trip exact); written atomically."""
    header = ",".join(['"time"'] + [f'"{c}"' for c in columns])
    fmt = ",".join(["%.17g"] * (1 + len(columns)))
    table = np.column_stack([np.asarray(t, float),
                             np.asarray(data, float).reshape(len(t), len(columns))])
    lines = [header]
    lines.extend(fmt % tuple(row) for row in table.tolist())
    return atomic_write_text(path, "\n".join(lines) + "\n")
