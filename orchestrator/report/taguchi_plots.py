"""PNG plot of the Taguchi L27 study (:mod:`orchestrator.studies.taguchi_study`).

:func:`effects_png` draws the main effects (mean S/N per level of every
factor, significant factors in red, the optimum level squared) and, when
the study ran its confirmation, the steering-wheel acceleration spectra of
the initial design and the optimum on the ISO road case.
"""

from __future__ import annotations

import os

import numpy as np
from matplotlib.figure import Figure

from orchestrator.report.plots import save_figure
from orchestrator.shimmy.signals import BAND_HZ

__all__ = ["effects_png"]


def effects_png(report: dict, path: str | os.PathLike) -> str:
    """Main-effects plot: mean S/N per level of every factor (significant
    factors highlighted) and, if present, the confirmation spectra."""
    spectra = report.get("_spectra")
    fig = Figure(figsize=(13, 7.5 if spectra is not None else 4.5))
    if spectra is not None:
        gs = fig.add_gridspec(2, 1, height_ratios=[1.1, 1])
        ax = fig.add_subplot(gs[0])
        ax2 = fig.add_subplot(gs[1])
    else:
        ax = fig.add_subplot(1, 1, 1)
        ax2 = None
    m = report["mean_sn_db"]
    sig = set(report["significant"])
    for i, f in enumerate(report["factors"]):
        y = report["level_means"][f["letter"]]
        x = 4 * i + np.arange(1, 4)
        col = "tab:red" if f["letter"] in sig else "tab:blue"
        ax.plot(x, y, "o-", color=col, lw=1.5 if f["letter"] in sig else 1.0)
        best = report["optimum"][f["letter"]]["level"]
        ax.plot(x[best - 1], y[best - 1], "s", mfc="none", mec="k", ms=9)
    ax.axhline(m, color="0.5", lw=0.8, ls="--")
    ax.set_xticks([4 * i + 2 for i in range(len(report["factors"]))])
    ax.set_xticklabels([f"{f['letter']}\n" + f["name"].replace("_", "\n", 1)
                        for f in report["factors"]], fontsize=7)
    ax.set_ylabel("mean S/N [dB] (levels 1, 2, 3)")
    ax.grid(True, alpha=0.3)
    ax.set_title(f"Taguchi L27 main effects (smaller-the-better); red: significant "
                 f"(F >= 4) {', '.join(report['significant']) or 'none'}; squares: optimum; "
                 f"predicted gain {report['predicted_gain_db']:.2f} dB", fontsize=9,
                 loc="left")
    if ax2 is not None:
        _confirmation_panel(ax2, report, spectra)
    fig.tight_layout()
    return save_figure(fig, os.fspath(path))


def _confirmation_panel(ax2, report, spectra):
    """Spectra of the initial design and the optimum of the confirmation run."""
    for key, col, lab in (("before", "0.3", "initial design"),
                          ("after", "tab:red", "optimum")):
        fk, A = np.asarray(spectra[key]["f_hz"]), np.asarray(spectra[key]["amplitude"])
        k = (fk > 1) & (fk <= 40)
        ax2.semilogy(fk[k], A[k], color=col, lw=0.8, label=lab)
    ax2.axvspan(*BAND_HZ, color="tab:orange", alpha=0.15)
    ax2.axvline(15.0, color="k", lw=0.6, ls=":")
    ax2.set_xlabel("frequency [Hz]")
    ax2.set_ylabel("steering-wheel acc. amplitude [rad/s2]", fontsize=8)
    ax2.grid(True, which="both", alpha=0.3)
    ax2.legend(fontsize=8)
    conf = report["confirmation"]
    ax2.set_title(f"Confirmation, {report['case']['speed_kmh']:g} km/h ISO "
                  f"{report['case']['road_class']}: 15 Hz "
                  f"{-100 * conf['reduction_15hz']:+.1f} %, 13-18 Hz band "
                  f"{-100 * conf['reduction_band']:+.1f} %", fontsize=9, loc="left")
