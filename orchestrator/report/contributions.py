"""Presentation of modal contributions
(:mod:`orchestrator.analysis.contributions`): the JSON table, a text table
and a bar chart of the shares."""

from __future__ import annotations

import os

__all__ = ["contribution_table", "format_contributions", "contributions_png"]


def contribution_table(result: dict, top: int | None = None) -> dict:
    """JSON-ready summary of a contribution result: output, inputs, band
    or wheel-order frequency [Hz], ``direct_share`` and the modes sorted by
    ``|share|`` (label, phase, frequency [Hz], damping ratio, share), the
    first ``top`` of them (all by default)."""
    modes = result["modes"] if top is None else result["modes"][:top]
    out = {"output": result["output"],
           "inputs": {k: (v if isinstance(v, (int, float)) else str(v))
                      for k, v in result["inputs"].items()},
           "speed_kmh": result["speed_kmh"], "direct_share": result["direct_share"],
           "modes": [{"label": m["label"], "phase": m["phase"],
                      "frequency_hz": m["frequency_hz"], "damping_ratio": m["damping_ratio"],
                      "share": m["share"]} for m in modes]}
    if "band_hz" in result:
        out["band_hz"] = result["band_hz"]
    if "frequency_hz" in result:
        out["frequency_hz"] = result["frequency_hz"]
    return out


def format_contributions(result: dict, top: int = 5) -> list[str]:
    """Text lines: the ``top`` modes by ``|share|`` of one result."""
    where = (f"{result['band_hz'][0]:g}-{result['band_hz'][1]:g} Hz" if "band_hz" in result
             else f"wheel order {result['frequency_hz']:.2f} Hz")
    lines = [f"modal contributions to {result['output']} ({where}, "
             f"{result['speed_kmh']:g} km/h; shares of the output power, sum 100 %):"]
    for m in result["modes"][:top]:
        lines.append(f"  {m['label']:<20} {m['phase']:<13} {m['frequency_hz']:7.2f} Hz  "
                     f"zeta {m['damping_ratio']:5.3f}  {100 * m['share']:7.1f} %")
    rest = 1.0 - sum(m["share"] for m in result["modes"][:top])
    lines.append(f"  {'other modes and direct term':<42}  {100 * rest:7.1f} %")
    return lines


def contributions_png(results: list[dict], path: str | os.PathLike, top: int = 8,
                      title: str = "") -> str:
    """Horizontal bars of the ``top`` shares [%] of each result (one panel
    per result), written atomically; returns the path."""
    from matplotlib.figure import Figure

    from orchestrator.report.plots import save_figure

    fig = Figure(figsize=(9, 1.2 + 2.6 * len(results)))
    for k, res in enumerate(results, start=1):
        ax = fig.add_subplot(len(results), 1, k)
        modes = res["modes"][:top][::-1]
        names = [f"{m['label']} {m['phase']} {m['frequency_hz']:.1f} Hz" for m in modes]
        shares = [100 * m["share"] for m in modes]
        ax.barh(range(len(modes)), shares,
                color=["tab:blue" if s >= 0 else "tab:red" for s in shares])
        ax.set_yticks(range(len(modes)))
        ax.set_yticklabels(names, fontsize=7)
        ax.axvline(0.0, color="k", lw=0.5)
        ax.grid(True, axis="x", lw=0.3)
        where = (f"{res['band_hz'][0]:g}-{res['band_hz'][1]:g} Hz" if "band_hz" in res
                 else f"wheel order {res['frequency_hz']:.2f} Hz")
        ax.set_title(f"{res['output']}, {where}, {res['speed_kmh']:g} km/h", fontsize=9,
                     loc="left")
        ax.set_xlabel("share of the output power [%]", fontsize=8)
        ax.tick_params(axis="x", labelsize=7)
    if title:
        fig.suptitle(title, fontsize=10, x=0.02, ha="left")
    fig.subplots_adjust(left=0.34, right=0.97, top=1.0 - 0.6 / fig.get_figheight(),
                        bottom=0.5 / fig.get_figheight(), hspace=0.6)
    return save_figure(fig, path)
