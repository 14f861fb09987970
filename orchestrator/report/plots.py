"""PNG plots of the command line (matplotlib's Agg canvas; pyplot and the
global backend are never touched, so importing this is side-effect free).

:func:`mode_shape_png` draws a mode shape as a 3D stick figure of the
hardpoints, undeformed (grey) and deformed (coloured, displacement scaled
for visibility), like the seed paper's Figures 8 and 9.  Files are written
atomically (temporary file in the same folder + ``os.replace``).
"""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the "3d" projection)

if TYPE_CHECKING:
    from fmus.suspension.mcpherson import Suspension
    from fmus.suspension.modal import Mode

__all__ = ["skeleton", "mode_displacements", "mode_shape_png", "save_figure"]

#: Colour of each group in the deformed shape.
COLOURS = {
    "knuckle": "tab:red",
    "wheel": "tab:red",
    "lower_arm": "tab:blue",
    "tie_rod": "tab:green",
    "rack": "tab:purple",
    "subframe": "tab:orange",
}
_GROUP_LABEL = {
    "knuckle": "wheel-knuckle-strut", "lower_arm": "lower arm", "tie_rod": "tie rod",
    "rack": "rack", "subframe": "subframe",
}


def skeleton(sus: Suspension, wheel_points: int = 36) -> list:
    """Polylines of the stick figure.

    Returns a list of ``(group, [Marker, ...])``: each polyline's points are
    markers on one body, so ``B_P q`` moves them with that body.  Per side:
    lower arm A bush - ball joint - G bush; ball joint - wheel centre -
    strut lower - strut top; tie rod inner - outer; the tire outline; shared:
    the rack between the inner tie-rod points and the subframe through its
    four body mounts and the lower-arm bushes.
    """
    from fmus.suspension.mcpherson import mirror

    mdl = sus.model
    hp = {k[:-2]: np.asarray(x, float) for k, x in sus.vehicle["hardpoints"].items()}
    r = float(sus.vehicle["tire"]["unloaded_radius_m"])
    P = {s: {k: mirror(x, s) for k, x in hp.items()} for s in ("left", "right")}
    sub = [P["left"]["subframe_mount_front"], P["left"]["lower_arm_front_bush"],
           P["left"]["lower_arm_rear_bush"], P["left"]["subframe_mount_rear"],
           P["right"]["subframe_mount_rear"], P["right"]["lower_arm_rear_bush"],
           P["right"]["lower_arm_front_bush"], P["right"]["subframe_mount_front"],
           P["left"]["subframe_mount_front"]]
    # drawn in this order: the subframe underneath, the rack on top
    lines = [("subframe", [mdl.marker("subframe", x) for x in sub])]
    for s in ("left", "right"):
        p = P[s]
        la, kn, tr = f"lower_arm_{s}", f"knuckle_{s}", f"tie_rod_{s}"
        lines.append(("lower_arm", [mdl.marker(la, p[k]) for k in
                                    ("lower_arm_front_bush", "lower_ball_joint",
                                     "lower_arm_rear_bush")]))
        lines.append(("knuckle", [mdl.marker(kn, p[k]) for k in
                                  ("lower_ball_joint", "wheel_centre", "strut_lower_mount",
                                   "strut_top_mount")]))
        lines.append(("knuckle", [mdl.marker(kn, p[k]) for k in
                                  ("strut_lower_mount", "tie_rod_outer")]))
        lines.append(("tie_rod", [mdl.marker(tr, p[k]) for k in
                                  ("tie_rod_inner", "tie_rod_outer")]))
        th = np.linspace(0.0, 2 * math.pi, wheel_points + 1)
        wc = p["wheel_centre"]
        lines.append(("wheel", [mdl.marker(kn, wc + r * np.array([math.cos(t), 0.0,
                                                                   math.sin(t)]))
                                for t in th]))
    lines.append(("rack", [mdl.marker("rack", P[s]["tie_rod_inner"]) for s in ("left", "right")]))
    return lines


def _ground_points(sus):
    """Body (ground) attachment points: strut tops and subframe mounts."""
    from fmus.suspension.mcpherson import mirror

    hp = sus.vehicle["hardpoints"]
    return np.array([mirror(hp[k], s) for s in ("left", "right")
                     for k in ("strut_top_mount_m", "subframe_mount_front_m",
                               "subframe_mount_rear_m")])


def mode_displacements(sus: Suspension, shape: np.ndarray, lines: list | None = None) -> list:
    """Reference points and displacements ``B_P q`` of every polyline."""
    mdl = sus.model
    q = np.real(np.asarray(shape))
    lines = skeleton(sus) if lines is None else lines
    out = []
    for group, markers in lines:
        ref = np.array([mdl.ref.point(m) for m in markers])
        disp = np.array([mdl.marker_jacobian(mdl.ref, m) @ q for m in markers])
        out.append((group, ref, disp))
    return out


def save_figure(fig: Figure, path: str | os.PathLike, dpi: int = 110) -> str:
    """Write ``fig`` as PNG atomically; create the folder if needed."""
    from orchestrator.cosim.files import atomic_write

    FigureCanvasAgg(fig)
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=dpi), ".png")


def _fmt_label(label, phase):
    text = label.replace("_", " ")
    if phase and phase != "none":
        text += ", " + phase.replace("_", " ")
    return text


def mode_shape_png(sus: Suspension, mode: Mode, path: str | os.PathLike, number: int | None = None,
                   max_displacement_m: float = 0.08, condition: str | None = None,
                   vehicle_name: str | None = None) -> str:
    """PNG of one mode shape: a 3D view, a view from behind and a top view.

    Parameters
    ----------
    sus : Suspension
    mode : fmus.suspension.modal.Mode
        Uses ``shape`` (full coordinates), ``frequency_hz``,
        ``damping_ratio``, ``label``, ``phase`` and ``energy``.
    path : str
        Output file (written atomically).
    max_displacement_m : float
        The largest drawn point displacement [m]; the mode shape is scaled
        to it (the scale factor is printed on the figure).
    """
    lines = skeleton(sus)
    data = mode_displacements(sus, mode.shape, lines)
    dmax = max(float(np.max(np.linalg.norm(d, axis=1))) for _, _, d in data)
    scale = max_displacement_m / dmax if dmax > 0 else 0.0
    ground = _ground_points(sus)

    fig = Figure(figsize=(13.0, 6.4))
    gs = fig.add_gridspec(2, 2, width_ratios=(1.25, 1.0), left=0.01, right=0.99,
                          bottom=0.07, top=0.88, wspace=0.08, hspace=0.28)
    ax3 = fig.add_subplot(gs[:, 0], projection="3d")
    ax_back = fig.add_subplot(gs[0, 1])
    ax_top = fig.add_subplot(gs[1, 1])
    # (axis index horizontal, vertical) of the 2D views; y is drawn with the
    # vehicle's left on the left of the picture (seen from behind / above).
    views = ((ax_back, 1, 2, "view from behind: y [m] (left side on the left)", "z [m]"),
             (ax_top, 1, 0, "top view: y [m]", "x [m] (forward up)"))

    _draw_shapes(ax3, views, data, scale, ground)
    _set_limits(ax3, views, data, ground)
    _annotate(fig, mode, number, scale, max_displacement_m, condition, vehicle_name)
    return save_figure(fig, path)


def _draw_shapes(ax3, views: tuple, data: list, scale: float, ground: np.ndarray) -> None:
    """Undeformed (grey) and scaled deformed lines of every part group in
    the 3D view and the 2D ``views``, and the fixed body mounts."""
    seen = set()
    for group, ref, disp in data:
        col = COLOURS[group]
        gkey = "knuckle" if group == "wheel" else group
        lab = _GROUP_LABEL[gkey] if gkey not in seen else None
        seen.add(gkey)
        lw = {"wheel": 1.2, "subframe": 1.6, "rack": 3.0}.get(group, 2.2)
        dfm = ref + scale * disp
        first = len(seen) == 1 and lab is not None
        ax3.plot(*ref.T, color="0.65", lw=1.0, label="undeformed" if first else None)
        ax3.plot(*dfm.T, color=col, lw=lw, label=lab,
                 marker=None if group == "wheel" else "o", ms=3)
        for ax, i, j, _, _ in views:
            ax.plot(ref[:, i], ref[:, j], color="0.7", lw=1.0)
            ax.plot(dfm[:, i], dfm[:, j], color=col, lw=lw * 0.8,
                    marker=None if group == "wheel" else "o", ms=2.5)
    ax3.scatter(*ground.T, marker="^", color="k", s=25, label="body mounts (fixed)")
    for ax, i, j, _, _ in views:
        ax.scatter(ground[:, i], ground[:, j], marker="^", color="k", s=14, zorder=3)


def _set_limits(ax3, views: tuple, data: list, ground: np.ndarray) -> None:
    """Common limits (the undeformed points plus 0.1 m), labels and the
    viewing angle of the 3D view and the 2D views."""
    allpts = np.vstack([r for _, r, _ in data] + [ground])
    lo, hi = allpts.min(0) - 0.1, allpts.max(0) + 0.1
    ax3.set_xlim(lo[0], hi[0])
    ax3.set_ylim(lo[1], hi[1])
    ax3.set_zlim(lo[2], hi[2])
    ax3.set_box_aspect(tuple(hi - lo))
    ax3.view_init(elev=22, azim=-125)
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.tick_params(labelsize=7)
    ax3.legend(loc="upper left", fontsize=8, frameon=False)
    for ax, i, j, xl, yl in views:
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlim(hi[i], lo[i])  # inverted: vehicle left (y > 0) on the left
        ax.set_ylim(lo[j], hi[j])
        ax.set_xlabel(xl, fontsize=8)
        ax.set_ylabel(yl, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, lw=0.3)


def _annotate(fig: Figure, mode: Mode, number: int | None, scale: float, max_displacement_m: float,
              condition: str | None, vehicle_name: str | None) -> None:
    """Title (frequency [Hz], damping ratio, label), the line on vehicle,
    condition and drawing scale, and the largest kinetic-energy shares."""
    num = f"Mode {number}: " if number is not None else ""
    title = (f"{num}{mode.frequency_hz:.2f} Hz, damping ratio {mode.damping_ratio:.3f} - "
             f"{_fmt_label(mode.label, mode.phase)}")
    fig.suptitle(title, fontsize=14, x=0.02, ha="left")
    sub = []
    if vehicle_name:
        sub.append(vehicle_name)
    if condition:
        sub.append(f"condition: {condition}")
    sub.append(f"grey: undeformed; colour: deformed, largest point displacement drawn "
               f"{max_displacement_m * 1e3:.0f} mm (shape x {scale:.3g})")
    fig.text(0.02, 0.905, " | ".join(sub), fontsize=8.5, ha="left", color="0.25")
    energy = getattr(mode, "energy", None) or {}
    if energy:
        top = sorted(energy.items(), key=lambda kv: -kv[1])[:4]
        txt = "kinetic energy: " + ", ".join(f"{k} {100 * v:.0f} %" for k, v in top if v >= 0.01)
        fig.text(0.02, 0.02, txt, fontsize=8.5, ha="left", color="0.25")
