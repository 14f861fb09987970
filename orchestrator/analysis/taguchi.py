"""Taguchi orthogonal arrays, signal-to-noise ratios and ANOVA with pooling.

Arrays (levels 1..3):

* L9(3^4): run ``r = 3a + b``; columns ``a, b, a+b, a+2b`` (mod 3).
* L27(3^13): run ``r = 9a + 3b + c``; columns ``a, b, a+b, 2a+b, c, a+c,
  2a+c, b+c, a+b+c, 2a+b+c, 2b+c, a+2b+c, 2a+2b+c`` (mod 3).  Every pair of
  columns is balanced (each of the 9 level pairs occurs 3 times).

Signal-to-noise ratios [dB] over the replicates ``y_i`` of a run (seed
paper Eq. 16 for smaller-the-better)::

    smaller:  eta = -10 log10(mean(y^2))
    larger:   eta = -10 log10(mean(1 / y^2))
    nominal:  eta = 10 log10(mean(y)^2 / var(y))

ANOVA on the S/N ratios (or on the raw responses, every replicate an
observation): ``SS_j = n_l sum_l (m_jl - m)^2`` with ``n_l`` observations
per level, 2 degrees of freedom per 3-level column, error = total minus the
assigned factors.  Pooling: while the error has no degrees of freedom, the
factor with the smallest SS is pooled; then, one at a time, the factor with
the smallest F below the threshold (4) is pooled, until every remaining
factor has F >= 4.  Pure sum of squares ``SS' = SS - dof V_e`` and
contribution ``rho = SS' / SS_T``.  Prediction at the optimum from the
significant (unpooled) factors: ``eta_opt = m + sum (m_j,best - m)`` with
the confidence interval ``+- sqrt(F(alpha; 1, f_e) V_e / n_eff)``,
``n_eff = N / (1 + sum of the significant factors' dof)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats

__all__ = ["TaguchiError", "l9", "l27", "is_orthogonal", "sn_ratio", "analyze",
           "TaguchiResult"]


class TaguchiError(ValueError):
    """Invalid array, responses or options."""


def l9() -> np.ndarray:
    """L9(3^4), shape (9, 4), levels 1..3."""
    rows = []
    for a in range(3):
        for b in range(3):
            rows.append([a, b, (a + b) % 3, (a + 2 * b) % 3])
    return np.array(rows, dtype=int) + 1


_L27 = ((1, 0, 0), (0, 1, 0), (1, 1, 0), (2, 1, 0), (0, 0, 1), (1, 0, 1), (2, 0, 1),
        (0, 1, 1), (1, 1, 1), (2, 1, 1), (0, 2, 1), (1, 2, 1), (2, 2, 1))


def l27() -> np.ndarray:
    """L27(3^13), shape (27, 13), levels 1..3 (generator of physics.md)."""
    rows = []
    for a in range(3):
        for b in range(3):
            for c in range(3):
                rows.append([(i * a + j * b + k * c) % 3 for i, j, k in _L27])
    return np.array(rows, dtype=int) + 1


def is_orthogonal(array: ArrayLike) -> bool:
    """True if every pair of columns contains each level pair equally often."""
    array = np.asarray(array)
    levels = np.unique(array)
    for i in range(array.shape[1]):
        for j in range(i + 1, array.shape[1]):
            counts = {}
            for a, b in zip(array[:, i], array[:, j]):
                counts[(a, b)] = counts.get((a, b), 0) + 1
            if len(counts) != len(levels) ** 2 or len(set(counts.values())) != 1:
                return False
    return True


def sn_ratio(responses: ArrayLike, goal: str = "smaller") -> np.ndarray:
    """S/N ratio [dB] per run (rows) over replicates (columns)."""
    y = np.atleast_2d(np.asarray(responses, dtype=float))
    if y.shape[0] == 1 and np.ndim(responses) == 1:
        y = y.T
    if not np.all(np.isfinite(y)):
        raise TaguchiError("responses contain NaN or infinite values")
    if goal == "smaller":
        ms = np.mean(y ** 2, axis=1)
        if np.any(ms <= 0):
            raise TaguchiError("smaller-the-better S/N needs a non-zero response in every run")
        return -10.0 * np.log10(ms)
    if goal == "larger":
        if np.any(y == 0):
            raise TaguchiError("larger-the-better S/N is undefined for a zero response")
        return -10.0 * np.log10(np.mean(1.0 / y ** 2, axis=1))
    if goal == "nominal":
        if y.shape[1] < 2:
            raise TaguchiError("nominal-the-best S/N needs at least 2 replicates per run")
        var = np.var(y, axis=1, ddof=1)
        if np.any(var <= 0):
            raise TaguchiError("nominal-the-best S/N is undefined for zero variance")
        return 10.0 * np.log10(np.mean(y, axis=1) ** 2 / var)
    raise TaguchiError(f"goal {goal!r}: allowed 'smaller', 'larger', 'nominal'")


@dataclass
class TaguchiResult:
    """Result of :func:`analyze`.

    ``anova`` rows (one per factor, then ``error`` and ``total``) have keys
    ``factor, ss, dof, variance, f, contribution, contribution_raw,
    pooled``; ``contribution`` uses the pure SS, ``contribution_raw`` is
    ``SS / SS_T``.
    """

    sn: np.ndarray | None
    level_means: dict
    anova: list
    optimum: dict
    predicted: float
    confidence_interval: float
    significant: list
    error_variance: float
    error_dof: int
    mean: float
    values: np.ndarray = field(repr=False, default=None)

    def as_dict(self) -> dict:
        return {"sn": None if self.sn is None else self.sn.tolist(),
                "level_means": {k: list(v) for k, v in self.level_means.items()},
                "anova": self.anova, "optimum": self.optimum, "predicted": self.predicted,
                "confidence_interval": self.confidence_interval,
                "significant": self.significant, "error_variance": self.error_variance,
                "error_dof": self.error_dof, "mean": self.mean}


def analyze(array: ArrayLike, responses: ArrayLike, goal: str = "smaller", on: str = "sn",
            factor_names: Sequence[str | None] | None = None, pool: bool = True,
            f_threshold: float = 4.0, alpha: float = 0.05) -> TaguchiResult:
    """Taguchi analysis of an orthogonal-array experiment.

    Parameters
    ----------
    array : array_like, shape (runs, columns)
        Levels 1..L of each run.
    responses : array_like, shape (runs,) or (runs, replicates)
    goal : {"smaller", "larger", "nominal"}
    on : {"sn", "raw"}
        ANOVA on the S/N ratios, or on the responses themselves (every
        replicate an observation).
    factor_names : list, optional
        One name per column; ``None`` marks an empty column (it goes to the
        error).  Default: "A", "B", ...
    pool : bool
        Pool as described in the module docstring.
    f_threshold : float
        F below which a factor is pooled.
    alpha : float
        Significance of the confidence interval.
    """
    X, Y, names = _checked_inputs(array, responses, on, factor_names)
    N = X.shape[0]
    sn, V, better = _observations(Y, goal, on)
    r = V.shape[1]
    m = float(V.mean())
    ss_total = float(np.sum((V - m) ** 2))
    dof_total = N * r - 1
    rows, level_means = _factor_rows(X, V, names, m, better)
    if pool:
        _pool(rows, ss_total, dof_total, f_threshold)
    ss_e, dof_e = _error(rows, ss_total, dof_total)
    ve = ss_e / dof_e if dof_e > 0 else math.nan
    out = _anova_table(rows, ss_total, dof_total, ss_e, dof_e, ve)
    sig = [x for x in rows if not x["pooled"]]
    optimum = {x["factor"]: x["_best"] for x in rows}
    predicted = m + sum(level_means[x["factor"]][optimum[x["factor"]] - 1] - m for x in sig)
    n_eff = N * r / (1 + sum(x["dof"] for x in sig))
    if dof_e > 0 and ve >= 0:
        ci = math.sqrt(stats.f.ppf(1 - alpha, 1, dof_e) * ve / n_eff)
    else:
        ci = math.nan
    return TaguchiResult(sn=sn if on == "sn" else sn, level_means=level_means, anova=out,
                         optimum=optimum, predicted=float(predicted),
                         confidence_interval=ci, significant=[x["factor"] for x in sig],
                         error_variance=ve, error_dof=dof_e, mean=m, values=V)


def _checked_inputs(array, responses, on: str,
                    factor_names) -> tuple[np.ndarray, np.ndarray, list]:
    """The array (runs, columns), the responses (runs, replicates) and one
    factor name per column, checked."""
    X = np.asarray(array)
    if X.ndim != 2 or not np.issubdtype(X.dtype, np.integer) or X.min() < 1:
        raise TaguchiError("array must be a 2-D integer array of levels 1..L")
    N, ncol = X.shape
    Y = np.asarray(responses, dtype=float)
    if Y.ndim == 1:
        Y = Y[:, None]
    if Y.shape[0] != N:
        raise TaguchiError(f"responses have {Y.shape[0]} runs, the array {N}")
    if not np.all(np.isfinite(Y)):
        raise TaguchiError("responses contain NaN or infinite values")
    if on not in ("sn", "raw"):
        raise TaguchiError(f"on {on!r}: allowed 'sn', 'raw'")
    names = [chr(ord("A") + i) for i in range(ncol)] if factor_names is None \
        else list(factor_names)
    if len(names) != ncol:
        raise TaguchiError(f"{len(names)} factor names for {ncol} columns")
    return X, Y, names


def _observations(Y: np.ndarray, goal: str, on: str) -> tuple[np.ndarray, np.ndarray, object]:
    """S/N ratios [dB] per run, the values the ANOVA works on (runs,
    observations per run) and ``np.argmax`` or ``np.argmin``, whichever
    picks the better level mean."""
    sn = sn_ratio(Y, goal)
    if on == "sn":
        return sn, sn[:, None], np.argmax  # S/N: larger is always better
    if goal == "nominal":
        raise TaguchiError("on='raw' with goal='nominal' needs a target: use on='sn'")
    return sn, Y, np.argmin if goal == "smaller" else np.argmax


def _factor_rows(X: np.ndarray, V: np.ndarray, names: list, m: float,
                 better) -> tuple[list[dict], dict]:
    """Per named column: ``SS_j = n_l sum_l (m_jl - m)^2``, its dof, the
    best level (``_best``), and the level means ``m_jl``."""
    rows, level_means = [], {}
    for j, name in enumerate(names):
        if name is None:
            continue
        levels = np.unique(X[:, j])
        means = np.array([V[X[:, j] == lv].mean() for lv in levels])
        counts = np.array([V[X[:, j] == lv].size for lv in levels])
        ss = float(np.sum(counts * (means - m) ** 2))
        level_means[name] = means
        rows.append({"factor": name, "ss": ss, "dof": len(levels) - 1, "pooled": False,
                     "_best": int(levels[better(means)])})
    return rows, level_means


def _error(rows: list[dict], ss_total: float, dof_total: int) -> tuple[float, int]:
    """Error SS (total minus the unpooled factors, >= 0) and its dof."""
    ss_e = ss_total - sum(x["ss"] for x in rows if not x["pooled"])
    dof_e = dof_total - sum(x["dof"] for x in rows if not x["pooled"])
    return max(ss_e, 0.0), dof_e


def _pool(rows: list[dict], ss_total: float, dof_total: int, f_threshold: float) -> None:
    """Mark factors ``pooled`` as the module docstring describes: first
    until the error has a degree of freedom, then while the smallest F is
    below ``f_threshold``."""
    while _error(rows, ss_total, dof_total)[1] <= 0:
        cand = [x for x in rows if not x["pooled"]]
        if len(cand) <= 1:
            break
        min(cand, key=lambda x: x["ss"])["pooled"] = True
    while True:
        ss_e, dof_e = _error(rows, ss_total, dof_total)
        if dof_e <= 0:
            break
        ve = ss_e / dof_e
        cand = [x for x in rows if not x["pooled"]]
        fs = [(x["ss"] / x["dof"]) / ve if ve > 0 else math.inf for x in cand]
        low = [(f, x) for f, x in zip(fs, cand) if f < f_threshold]
        if not low or len(cand) <= 1:
            break
        min(low, key=lambda p: p[0])[1]["pooled"] = True


def _anova_table(rows: list[dict], ss_total: float, dof_total: int, ss_e: float, dof_e: int,
                 ve: float) -> list[dict]:
    """ANOVA rows (:class:`TaguchiResult`): the factors, ``error``, ``total``."""
    out = []
    for x in rows:
        var = x["ss"] / x["dof"]
        f = var / ve if (dof_e > 0 and ve > 0 and not x["pooled"]) else math.nan
        pure = x["ss"] - x["dof"] * ve if (dof_e > 0 and not x["pooled"]) else math.nan
        out.append({"factor": x["factor"], "ss": x["ss"], "dof": x["dof"], "variance": var,
                    "f": f, "contribution": pure / ss_total if ss_total > 0 else math.nan,
                    "contribution_raw": x["ss"] / ss_total if ss_total > 0 else math.nan,
                    "pooled": x["pooled"]})
    sig = [x for x in rows if not x["pooled"]]
    pure_sig = sum(x["ss"] - x["dof"] * ve for x in sig) if dof_e > 0 else math.nan
    out.append({"factor": "error", "ss": ss_e, "dof": dof_e, "variance": ve, "f": math.nan,
                "contribution": (ss_total - pure_sig) / ss_total if ss_total > 0 else math.nan,
                "contribution_raw": ss_e / ss_total if ss_total > 0 else math.nan,
                "pooled": False})
    out.append({"factor": "total", "ss": ss_total, "dof": dof_total,
                "variance": ss_total / dof_total if dof_total else math.nan, "f": math.nan,
                "contribution": 1.0, "contribution_raw": 1.0, "pooled": False})
    return out
