"""PNG plots of the run-up study (:mod:`orchestrator.studies.runup`), like
the seed paper's Figures 3, 4, 5 and 10.

The study computes; this module draws its result: :func:`runup_pngs` writes
``time.png`` (acceleration against time per mass), ``campbell.png``
(speed-frequency contour with the wheel order), ``tracking.png``
(wheel-order amplitude against speed) and ``spectrum.png`` (whole-run
spectra); :func:`comparison_png` the ISO D spectra before and after an
optimization.  Matplotlib's Agg canvas is used through
:func:`orchestrator.report.plots.save_figure` (atomic writes, no pyplot).
"""

from __future__ import annotations

import math
import os

import numpy as np
from matplotlib import colormaps
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure

from orchestrator.report.plots import save_figure
from orchestrator.shimmy.signals import BAND_HZ
from orchestrator.studies.runup import FS_OUT, NFFT, campbell, spectrum, wheel_order_hz

__all__ = ["runup_pngs", "time_png", "campbell_png", "tracking_png", "spectrum_png",
           "comparison_png"]


def runup_pngs(result: dict, out_dir: str, title: str = "shipped vehicle") -> dict:
    """Write the four run-up PNGs of a :func:`~orchestrator.studies.runup.runup_study`
    result into ``out_dir``; returns ``{"time_png": path, "campbell_png": ...,
    "tracking_png": ..., "spectrum_png": ...}``."""
    cases = result["cases"]
    return {
        "time_png": time_png(cases, os.path.join(out_dir, "time.png"), title),
        "campbell_png": campbell_png(cases, os.path.join(out_dir, "campbell.png"), title),
        "tracking_png": tracking_png(cases, os.path.join(out_dir, "tracking.png"), title),
        "spectrum_png": spectrum_png(cases, os.path.join(out_dir, "spectrum.png"), title)}


def _mass_label(c):
    s = f"{c['unbalance_g']:g} g"
    if c.get("residual_g"):
        s += f" (+{c['residual_g']:g} g residual)"
    return s


def _colours(n):
    cmap = colormaps["viridis"]
    return [cmap(0.9 * i / max(n - 1, 1)) for i in range(n)]


def time_png(cases: list, path: str, title: str = "") -> str:
    """Figure 3: steering-wheel rotational acceleration against time (one
    panel per mass, the vehicle speed on the right axis)."""
    fig = Figure(figsize=(11, 1.9 * len(cases) + 1.0))
    axes = fig.subplots(len(cases), 1, sharex=True, squeeze=False)[:, 0]
    lim = max(float(np.max(np.abs(c["accel160"]))) for c in cases) or 1.0
    for ax, c in zip(axes, cases):
        ax.plot(c["t160"], c["accel160"], lw=0.5, color="tab:blue")
        ax.set_ylim(-1.05 * lim, 1.05 * lim)
        ax.set_ylabel("rad/s2", fontsize=8)
        ax.grid(True, lw=0.3)
        ax.text(0.01, 0.85, _mass_label(c), transform=ax.transAxes, fontsize=8)
        ax2 = ax.twinx()
        ax2.plot(c["t160"], c["speed160_kmh"], lw=0.8, color="tab:red")
        ax2.set_ylabel("km/h", fontsize=8, color="tab:red")
        ax2.tick_params(labelsize=7, colors="tab:red")
        ax.tick_params(labelsize=7)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"Steering-wheel rotational acceleration, run-up 40-140 km/h - {title}",
                 fontsize=11, x=0.02, ha="left")
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    return save_figure(fig, path)


def campbell_png(cases: list, path: str, title: str = "", fmax: float = 40.0) -> str:
    """Figure 4: speed (vertical) against frequency (horizontal) contour of
    the steering-wheel acceleration per mass, with the wheel order."""
    n = len(cases)
    ncol = min(n, 3)
    nrow = math.ceil(n / ncol)
    fig = Figure(figsize=(4.6 * ncol, 4.2 * nrow + 0.6))
    axes = fig.subplots(nrow, ncol, squeeze=False).ravel()
    for ax, c in zip(axes, cases):
        sel = c["t160"] >= c.get("settle_s", 0.0)
        f, sp, A = campbell(c["t160"][sel], c["accel160"][sel], c["speed160_kmh"][sel] / 3.6)
        keep = f <= fmax
        if A.size == 0:
            continue
        top = float(A[:, keep].max()) or 1.0
        mesh = ax.pcolormesh(f[keep], sp, np.maximum(A[:, keep], top * 1e-3), shading="auto",
                             cmap="jet", norm=LogNorm(vmin=top * 1e-3, vmax=top))
        v = np.linspace(sp.min(), sp.max(), 50)
        fo = wheel_order_hz(v / 3.6, c["r_roll_m"])
        ax.plot(fo, v, "w--", lw=1.2, label="wheel order")
        ax.plot(2 * fo, v, "w:", lw=0.8, label="2nd order")
        if c.get("peak_speed_kmh"):
            ax.plot([c["peak_frequency_hz"]], [c["peak_speed_kmh"]], "w+", ms=12, mew=2)
        ax.set_xlim(0, fmax)
        ax.set_ylim(sp.min(), sp.max())
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel("vehicle speed [km/h]")
        ax.set_title(_mass_label(c), fontsize=9)
        ax.legend(fontsize=7, loc="lower right")
        fig.colorbar(mesh, ax=ax, label="amplitude [rad/s2]")
    for ax in axes[n:]:
        ax.set_visible(False)
    fig.suptitle(f"Contour of the steering-wheel rotational acceleration (2 s Hann segments) "
                 f"- {title}", fontsize=11, x=0.02, ha="left")
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return save_figure(fig, path)


def tracking_png(cases: list, path: str, title: str = "") -> str:
    """Figure 5: wheel-order amplitude against speed, one curve per mass."""
    fig = Figure(figsize=(9, 5.5))
    ax = fig.add_subplot(1, 1, 1)
    for c, col in zip(cases, _colours(len(cases))):
        trk = c["tracking"]
        ax.plot(trk["speeds_kmh"], trk["amplitude"], color=col, lw=1.4, label=_mass_label(c))
        if c.get("peak_speed_kmh"):
            ax.plot([c["peak_speed_kmh"]], [c["peak_amplitude"]], "o", color=col, ms=5)
    ax.axvspan(100, 120, color="tab:orange", alpha=0.12, label="paper: peak 100-120 km/h")
    ax.set_xlabel("vehicle speed [km/h]")
    ax.set_ylabel("wheel-order amplitude of the steering-wheel\nrotational acceleration "
                  "[rad/s2]")
    sec = ax.secondary_xaxis("top", functions=(
        lambda v: wheel_order_hz(np.asarray(v) / 3.6, cases[0]["r_roll_m"]),
        lambda f: np.asarray(f) * 2 * math.pi * cases[0]["r_roll_m"] * 3.6))
    sec.set_xlabel("wheel-order frequency [Hz]", fontsize=8)
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=8, frameon=False)
    soft = cases[0].get("softening")
    sub = f", softening {soft:g}/mm" if soft else ", linear model"
    ax.set_title(f"First-order tracking, effect of the unbalance mass{sub} - {title}",
                 fontsize=10, loc="left")
    fig.tight_layout()
    return save_figure(fig, path)


def spectrum_png(cases: list, path: str, title: str = "", fmax: float = 40.0) -> str:
    """Whole-run amplitude spectra (8192-point FFT at 160 Hz) per mass."""
    fig = Figure(figsize=(10, 5))
    ax = fig.add_subplot(1, 1, 1)
    for c, col in zip(cases, _colours(len(cases))):
        sel = c["t160"] >= c.get("settle_s", 0.0)
        f, A = spectrum(c["accel160"][sel], window="boxcar")
        k = (f > 0) & (f <= fmax)
        ax.semilogy(f[k], np.maximum(A[k], 1e-12), color=col, lw=0.8, label=_mass_label(c))
    ax.axvspan(*BAND_HZ, color="tab:orange", alpha=0.15, label="13-18 Hz band")
    ax.set_xlabel(f"frequency [Hz] (8192-point FFT at 160 Hz, resolution "
                  f"{FS_OUT / NFFT:.4f} Hz)")
    ax.set_ylabel("amplitude [rad/s2]")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=8, frameon=False)
    ax.set_title(f"Spectrum of the steering-wheel rotational acceleration over the run-up "
                 f"(uniform window) - "
                 f"{title}", fontsize=10, loc="left")
    fig.tight_layout()
    return save_figure(fig, path)


def comparison_png(before: dict, after: dict, path: str, labels: tuple = ("before", "after"),
                   fmax: float = 40.0) -> str:
    """Figure 10: spectra of the 120 km/h ISO D case before and after
    (two :func:`~orchestrator.studies.runup.iso_d_case` results) [rad/s2]."""
    fig = Figure(figsize=(10, 5))
    ax = fig.add_subplot(1, 1, 1)
    for case, lab, col in ((before, labels[0], "tab:red"), (after, labels[1], "tab:blue")):
        f, A = case["f_hz"], case["amplitude"]
        k = (f > 0) & (f <= fmax)
        ax.plot(f[k], A[k], color=col, lw=0.8,
                label=f"{lab}: 13-18 Hz RMS {case['band_rms_rad_s2']:.4g} rad/s2")
    ax.axvspan(*BAND_HZ, color="tab:orange", alpha=0.15)
    red = 1.0 - after["band_rms_rad_s2"] / before["band_rms_rad_s2"]
    ax.set_xlabel(f"frequency [Hz] (resolution {before['resolution_hz']:.4f} Hz)")
    ax.set_ylabel("amplitude [rad/s2]")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=8, frameon=False)
    ax.set_title(f"Steering-wheel rotational acceleration, {before['speed_kmh']:g} km/h, "
                 f"ISO {before['road_class']} road: band level {100 * red:+.1f} % "
                 "reduction", fontsize=10, loc="left")
    fig.tight_layout()
    return save_figure(fig, path)
