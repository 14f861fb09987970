"""Stability map: eigenvalues of the assembled linear shimmy system against
speed.

At each speed the system is :func:`orchestrator.analysis.monolithic.linear_system`
(rolling suspension + two linearized tires + steering column, hands-off by
default).  Its eigenvalues ``s`` give per mode the natural frequency
``|s| / 2 pi``, damped frequency ``Im(s) / 2 pi`` and damping ratio
``zeta = -Re(s) / |s|`` (as :mod:`fmus.suspension.modal`); a real
eigenvalue is a first-order (non-oscillating) mode with ``zeta = +-1``.
``zeta < 0`` is a self-excited mode: flagged with its speed range.

Modes are the eigenvalues with ``Im(s) >= 0`` (one per conjugate pair, plus
the real ones).  They are tracked from one speed to the next by the MAC of
their state eigenvectors (:func:`fmus.suspension.modal.mac`) plus a small
eigenvalue-distance term, assigned one-to-one (Hungarian algorithm); a mode
that appears (two real eigenvalues merging into a pair, or splitting) starts
or ends a track.

Labels: the participation factors ``p_k = |v_k w_k|`` (right times left
eigenvector, unit-free, summing to 1 over the states) split each mode over
the subsystems.  When the suspension dominates, the suspension part of the
eigenvector, mapped to the 48 coordinates, is labelled by
:func:`fmus.suspension.modal.label_mode` (``wheel_hop``,
``wheel_longitudinal``, ``wheel_camber``, ``steer``, ``subframe_*``, ...,
phase ``in_phase``/``out_of_phase``/``left``/``right``); a tire-dominated
mode is ``tire_relaxation`` (lateral contact-point state) or ``wheel_spin``
(longitudinal contact point and spin), a steering-column-dominated one
``steering_column`` -- unless its suspension part is a ``steer`` shape
carrying at least 20 % participation: the hands-off steering wheel turning
with rack and road wheels (the low-speed shimmy mode) is labelled ``steer``.
A track's label is the most frequent one along it.  The ``steer`` phase
``out_of_phase`` means both wheels steering the same way (antisymmetric
under the y -> -y mirror, as in :func:`fmus.suspension.modal.label_mode`).
"""

from __future__ import annotations

import math
import os
from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["StabilityError", "DEFAULT_SPEEDS_KMH", "eigen_analysis", "stability_map",
           "mode_table", "stability_png"]

#: Default speed grid [km/h].
DEFAULT_SPEEDS_KMH = tuple(float(v) for v in range(10, 201, 5))

#: Damping ratios below this are flagged unstable (round-off margin).
ZETA_TOL = -1e-9


class StabilityError(ValueError):
    """Bad stability request (speeds)."""


def _check_speeds(speeds_kmh):
    try:
        v = np.asarray([float(x) for x in speeds_kmh], dtype=float)
    except (TypeError, ValueError):
        raise StabilityError(f"speeds = {speeds_kmh!r}: allowed numbers > 0 km/h") from None
    if v.size == 0:
        raise StabilityError("speeds: at least one speed is needed (allowed > 0 km/h)")
    bad = [x for x in v if not (math.isfinite(x) and x > 0)]
    if bad:
        raise StabilityError(f"speed = {bad[0]!r} km/h: allowed > 0 (at standstill the "
                             "rolling tire has no slip damping and the model is singular)")
    return np.unique(v)


class _Context:
    """What is speed-independent: the suspension model for labelling and the
    subsystem state ranges of the interconnection."""

    def __init__(self, vehicle):
        from fmus.suspension.mcpherson import build_suspension
        from fmus.suspension.modal import partition
        from fmus.suspension.statespace import state_space_matrices

        self.sus = build_suspension(vehicle, "rolling")
        self.asm = self.sus.assemble()
        self.Dm = partition(self.asm.Phi_q)[0]
        self.k = self.Dm.shape[1]
        self.ss = state_space_matrices(self.sus, self.asm)
        self.S = self.sus.mirror_operator()


def eigen_analysis(vehicle: dict | None = None, speed_kmh: float = 120.0,
                   case: dict | None = None, _ctx: _Context | None = None) -> dict:
    """Eigenvalues, frequencies, damping ratios and labels at one speed.

    Returns
    -------
    dict
        ``speed_kmh``, ``eigenvalues`` (all, complex ndarray), ``modes``: a
        list (one per eigenvalue with ``Im >= 0``) of dicts ``eigenvalue``,
        ``frequency_hz``, ``damped_frequency_hz``, ``damping_ratio``,
        ``label``, ``phase``, ``participation`` ({subsystem: share}), and
        ``vectors`` (n_states, n_modes) the right eigenvectors of the modes.
    """
    from fmus.suspension.modal import label_mode
    from orchestrator.analysis.monolithic import label, linear_system
    from orchestrator.shimmy.system import case_parameters

    v = _check_speeds([speed_kmh])[0]
    ctx = _Context(vehicle) if _ctx is None else _ctx
    case = case_parameters(speed_kmh=v) if case is None else case
    outs = ["suspension.x_left", "steering.steering_torque"]
    sys = linear_system(vehicle, case, speed=v / 3.6, outputs=outs)
    A = np.asarray(sys.A)
    n, ns = A.shape[0], 2 * ctx.k
    # The steering column: the lower column's two states (inside the
    # suspension instance, after the Eq. 13 states) and the upper column's
    # two (the steering instance, last).
    n_gear, n_upper = 2, 2
    n_tire = (n - ns - n_gear - n_upper) // 2
    steer = np.r_[ns:ns + n_gear, n - n_upper:n]
    _check_layout(sys, ctx, ns, steer, label)
    t0 = ns + n_gear
    groups = {"suspension": slice(0, ns), "tire_left": slice(t0, t0 + n_tire),
              "tire_right": slice(t0 + n_tire, t0 + 2 * n_tire), "steering": steer}

    lam, V = np.linalg.eig(A)
    W = np.linalg.inv(V)  # rows: left eigenvectors, W V = I
    part = np.abs(V * W.T)  # p[k, i] = |V[k, i] W[i, k]|
    part = part / part.sum(axis=0, keepdims=True)
    tol = 1e-9 * max(np.abs(lam).max(), 1.0)
    sel = np.flatnonzero(lam.imag >= -tol)
    sel = sel[np.argsort(np.abs(lam[sel]), kind="stable")]
    modes = []
    for i in sel:
        s = lam[i]
        share = {g: float(part[sl, i].sum()) for g, sl in groups.items()}
        lbl, phase = _label(ctx, V[:, i], part[:, i], share, groups, n_tire, label_mode)
        mag = abs(s)
        modes.append({"eigenvalue": complex(s), "frequency_hz": mag / (2 * math.pi),
                      "damped_frequency_hz": max(s.imag, 0.0) / (2 * math.pi),
                      "damping_ratio": float(-s.real / mag) if mag > 0 else 0.0,
                      "label": lbl, "phase": phase, "participation": share})
    return {"speed_kmh": float(v), "eigenvalues": lam, "modes": modes, "vectors": V[:, sel],
            "A": A}


def _check_layout(sys, ctx, ns, steer, label):
    """python-control stacks subsystem states in list order: suspension
    (Eq. 13, then the lower column) first, the upper column last.  Check it
    on the wheel-centre x (Eq. 13 states only) and the torsion-bar torque
    (column states only)."""
    C = np.asarray(sys.C)
    from fmus.suspension.statespace import output_names

    row = ctx.ss.C[output_names().index("x_left")]
    i = sys.output_labels.index(label("suspension.x_left"))
    j = sys.output_labels.index(label("steering.steering_torque"))
    scale = np.abs(row).max()
    ok = (np.allclose(C[i, :ns], row, atol=1e-9 * scale)
          and np.allclose(C[i, ns:], 0.0, atol=1e-9 * scale)
          and np.allclose(np.delete(C[j], steer), 0.0, atol=1e-9 * np.abs(C[j]).max()))
    if not ok:
        raise RuntimeError("linear_system no longer stacks suspension states first and "
                           "steering states last; orchestrator.analysis.stability needs updating")


def _realify(x):
    """The complex vector rotated to be as real as possible."""
    theta = -0.5 * np.angle(np.sum(x * x))
    return np.real(x * np.exp(1j * theta))


def _label(ctx, v, p, share, groups, n_tire, label_mode):
    main = max(share, key=share.get)
    q = ctx.Dm @ _realify(v[:ctx.k]) if np.any(v[:ctx.k]) else None
    sus_phase = None
    if q is not None and np.linalg.norm(q) > 0:
        sus_label, sus_phase, _ = label_mode(ctx.sus, q, ctx.asm.M, ctx.S)
    if main == "suspension" and sus_phase is not None:
        return sus_label, sus_phase
    if main == "steering":
        # The hands-off steering wheel turning with the rack and road wheels
        # (the low-speed shimmy mode) is a steer mode, not a column mode.
        if sus_phase is not None and sus_label == "steer" and share["suspension"] >= 0.2:
            return "steer", sus_phase
        return "steering_column", sus_phase or "none"
    # tire dominated: which tire state, and which side
    left, right = share["tire_left"], share["tire_right"]
    tl, tr = groups["tire_left"], groups["tire_right"]
    lateral = p[tl.stop - 1] + p[tr.stop - 1]          # y_c is the last tire state
    longitudinal = p[tl].sum() + p[tr].sum() - lateral  # q (and omega)
    lbl = "tire_relaxation" if lateral >= longitudinal else "wheel_spin"
    side = left / max(left + right, 1e-300)
    if side > 0.8:
        phase = "left"
    elif side < 0.2:
        phase = "right"
    else:
        phase = sus_phase if sus_phase in ("in_phase", "out_of_phase") else "none"
    return lbl, phase


def _track(prev, cur):
    """Assignment prev-mode index -> cur-mode index (dict) by MAC and
    eigenvalue distance."""
    from scipy.optimize import linear_sum_assignment

    from fmus.suspension.modal import mac

    M = mac(prev["vectors"], cur["vectors"])
    lp = np.array([m["eigenvalue"] for m in prev["modes"]])
    lc = np.array([m["eigenvalue"] for m in cur["modes"]])
    dist = np.abs(lp[:, None] - lc[None, :]) / (np.abs(lp)[:, None] + np.abs(lc)[None, :]
                                                 + 1e-9)
    cost = (1.0 - M) + dist
    r, c = linear_sum_assignment(cost)
    # A pair with almost no MAC and far apart is not the same mode.
    return {int(i): int(j) for i, j in zip(r, c) if M[i, j] > 0.2 or dist[i, j] < 0.05}


def stability_map(vehicle: dict | None = None,
                  speeds_kmh: Sequence[float] = DEFAULT_SPEEDS_KMH, case: dict | None = None,
                  scheduler: Any = "serial", progress: bool = False) -> dict:
    """Modes of the assembled system tracked over speed.

    Parameters
    ----------
    vehicle : dict, optional
        Vehicle data set (default: shipped).
    speeds_kmh : sequence of float
        Speeds [km/h], > 0 (sorted, duplicates dropped).
    case : dict, optional
        Instance -> parameters (tire and steering parameters matter; e.g.
        ``{"steering": {...hand parameters...}}``); default
        :func:`orchestrator.system.case_parameters`.
    scheduler : "serial", None, str or distributed.Client
        ``"serial"`` (default): the speeds one after the other, sharing the
        speed-independent model; otherwise one :func:`eigen_analysis` task
        per speed on dask (:func:`orchestrator.cosim.distributed.run_tasks`: None
        a local cluster, an address or a Client an existing one).  Same
        result either way.
    progress : bool
        Progress bar on stderr (distributed only).

    Returns
    -------
    dict
        ``speeds_kmh`` (n_v,), ``analyses`` (one :func:`eigen_analysis`
        per speed), ``tracks``: list of dicts ``id``, ``label``, ``phase``,
        ``frequency_hz``, ``damped_frequency_hz``, ``damping_ratio``,
        ``real_part`` (arrays over speeds, NaN where the track is absent),
        ``labels`` (per speed), ``unstable`` (bool); ``unstable``: list of
        flagged modes with ``speed_range_kmh`` [first, last unstable grid
        speed], ``onset_kmh`` (the speed at the fast end of the range where
        the damping ratio crosses zero, refined between grid speeds by
        Brent's method to 0.01 km/h; None if still unstable at the last
        speed), ``min_damping_ratio``, ``frequency_hz`` range;
        ``stable_above_kmh``: the speed above which every mode is stable
        (None if the system is stable everywhere on the grid, NaN if unstable
        at the highest speed).
    """
    from orchestrator.shimmy.system import case_parameters

    speeds = _check_speeds(speeds_kmh)
    ctx = _Context(vehicle)
    cases = [case_parameters(speed_kmh=v) if case is None else case for v in speeds]
    if isinstance(scheduler, str) and scheduler == "serial":
        analyses = [eigen_analysis(vehicle, v, c, _ctx=ctx) for v, c in zip(speeds, cases)]
    else:
        from orchestrator.cosim.distributed import run_tasks

        analyses = run_tasks(eigen_analysis, [(vehicle, float(v), c) for v, c in
                                              zip(speeds, cases)],
                             scheduler=scheduler, progress=progress, label="stability speeds")
    out = _track_summaries(_mode_tracks(analyses), analyses)
    unstable = _unstable_ranges(out, vehicle, case, ctx, speeds, analyses)
    stable_above = _stable_above(out, unstable, speeds)
    for t in out:
        del t["_index"]
    return {"speeds_kmh": speeds, "analyses": analyses, "tracks": out, "unstable": unstable,
            "stable_above_kmh": stable_above}


def _mode_tracks(analyses: list) -> list[list]:
    """Modes followed from speed to speed (:func:`_track`): per track, the
    mode index at each speed (None where absent); an unmatched mode starts
    a new track."""
    nv = len(analyses)
    tracks = []  # each: list of mode index per speed (None = absent)
    active = {}  # mode index at the previous speed -> track number
    for j, an in enumerate(analyses):
        if j == 0:
            assign = {}
        else:
            assign = _track(analyses[j - 1], an)
        new_active = {}
        for prev_i, cur_i in assign.items():
            t = active.get(prev_i)
            if t is not None:
                tracks[t][j] = cur_i
                new_active[cur_i] = t
        for i in range(len(an["modes"])):
            if i not in new_active:
                tracks.append([None] * nv)
                tracks[-1][j] = i
                new_active[i] = len(tracks) - 1
        active = new_active
    return tracks


def _track_summaries(tracks: list[list], analyses: list) -> list[dict]:
    """One dict per track: frequencies [Hz], damping ratio [-] and real part
    [1/s] over speed (NaN where absent), the most common label and phase,
    ``unstable``, ``_index`` (the track's mode indices); ordered by
    frequency at the first speed where each exists and numbered ``id``."""
    nv = len(analyses)
    out = []
    for idx in tracks:
        arr = {k: np.full(nv, np.nan) for k in ("frequency_hz", "damped_frequency_hz",
                                                "damping_ratio", "real_part")}
        labels = [None] * nv
        for j, i in enumerate(idx):
            if i is None:
                continue
            m = analyses[j]["modes"][i]
            for k in ("frequency_hz", "damped_frequency_hz", "damping_ratio"):
                arr[k][j] = m[k]
            arr["real_part"][j] = m["eigenvalue"].real
            labels[j] = (m["label"], m["phase"])
        present = [x for x in labels if x is not None]
        (lbl, phase), _ = Counter(present).most_common(1)[0]
        out.append({"label": lbl, "phase": phase, **arr, "_index": idx,
                    "labels": [None if x is None else x[0] for x in labels],
                    "unstable": bool(np.any(arr["damping_ratio"] < ZETA_TOL))})
    # Order by frequency at the first speed where each track exists.
    out.sort(key=lambda t: (float(t["frequency_hz"][np.flatnonzero(
        np.isfinite(t["frequency_hz"]))[0]]), t["label"]))
    for k, t in enumerate(out, start=1):
        t["id"] = f"mode_{k:02d}"
    return out


def _unstable_ranges(out: list[dict], vehicle, case, ctx, speeds: np.ndarray,
                     analyses: list) -> list[dict]:
    """Each contiguous run of grid speeds [km/h] where a track is unstable,
    with its onset refined by :func:`_refine_onset` (None if the run reaches
    the last speed)."""
    nv = len(speeds)
    unstable = []
    for t in out:
        z = t["damping_ratio"]
        bad = np.flatnonzero(z < ZETA_TOL)
        if bad.size == 0:
            continue
        # Contiguous unstable ranges on the grid.
        for run in np.split(bad, np.flatnonzero(np.diff(bad) > 1) + 1):
            lo, hi = int(run[0]), int(run[-1])
            onset = None
            if hi + 1 < nv and np.isfinite(z[hi + 1]):
                onset = _refine_onset(vehicle, case, ctx, speeds[hi], speeds[hi + 1],
                                      analyses[hi]["vectors"][:, t["_index"][hi]])
            f = t["frequency_hz"][lo:hi + 1]
            unstable.append({"mode": t["id"], "label": t["label"], "phase": t["phase"],
                             "speed_range_kmh": [float(speeds[lo]), float(speeds[hi])],
                             "onset_kmh": onset,
                             "min_damping_ratio": float(np.nanmin(z[lo:hi + 1])),
                             "frequency_hz": [float(np.nanmin(f)), float(np.nanmax(f))]})
    return unstable


def _stable_above(out: list[dict], unstable: list[dict], speeds: np.ndarray) -> float | None:
    """Speed [km/h] above which every mode is stable: None if none is ever
    unstable, NaN if one is at the highest speed."""
    if not unstable:
        return None
    nv = len(speeds)
    any_bad = np.array([any(t["damping_ratio"][j] < ZETA_TOL for t in out)
                        for j in range(nv)])
    last = int(np.flatnonzero(any_bad)[-1])
    if last == nv - 1:
        return float("nan")
    cands = [u["onset_kmh"] for u in unstable
             if u["speed_range_kmh"][1] == float(speeds[last]) and u["onset_kmh"]]
    return max(cands) if cands else float(speeds[last + 1])


def _refine_onset(vehicle, case, ctx, v0, v1, vec0, xtol_kmh=0.01):
    """Speed in [v0, v1] where the damping ratio of the mode whose
    eigenvector at ``v0`` is ``vec0`` crosses zero (Brent's method; the
    mode is followed by MAC at every trial speed)."""
    from scipy.optimize import brentq

    from fmus.suspension.modal import mac
    from orchestrator.analysis.monolithic import linear_system
    from orchestrator.shimmy.system import case_parameters

    ref = {"vec": vec0}

    def zeta(v):
        c = case_parameters(speed_kmh=v) if case is None else case
        A = np.asarray(linear_system(vehicle, c, speed=v / 3.6,
                                     outputs=["steering.steering_torque"]).A)
        lam, V = np.linalg.eig(A)
        up = np.flatnonzero(lam.imag >= -1e-9 * max(np.abs(lam).max(), 1.0))
        j = up[int(np.argmax(mac(ref["vec"][:, None], V[:, up])[0]))]
        return float(-lam[j].real / abs(lam[j]))

    z0, z1 = zeta(v0), zeta(v1)
    if not (z0 < 0 <= z1 or z1 < 0 <= z0):
        return float(v0 + (v1 - v0) * z0 / (z0 - z1)) if z0 != z1 else float(v1)
    return float(brentq(zeta, v0, v1, xtol=xtol_kmh))


def mode_table(result: dict) -> list[dict]:
    """JSON-ready table: per track its label, phase and per-speed
    frequency [Hz] and damping ratio (None where absent)."""
    def clean(a):
        return [None if not np.isfinite(x) else float(x) for x in a]

    return [{"id": t["id"], "label": t["label"], "phase": t["phase"],
             "unstable": t["unstable"], "frequency_hz": clean(t["frequency_hz"]),
             "damped_frequency_hz": clean(t["damped_frequency_hz"]),
             "damping_ratio": clean(t["damping_ratio"])} for t in result["tracks"]]


def stability_png(result: dict, path: str | os.PathLike, fmax_hz: float = 60.0,
                  vehicle_name: str | None = None) -> str:
    """Frequency and damping ratio against speed (oscillating modes below
    ``fmax_hz``; unstable ones highlighted); returns the path."""
    from matplotlib.figure import Figure

    from orchestrator.report.plots import save_figure

    v = result["speeds_kmh"]
    fig = Figure(figsize=(13, 8))
    af, az = fig.subplots(2, 1, sharex=True)
    palette = [c for c in (f"C{i}" for i in range(10)) if c != "C3"]  # C3 = red
    k = 0
    for t in result["tracks"]:
        osc = np.isfinite(t["damped_frequency_hz"]) & (t["damped_frequency_hz"] > 0)
        if not np.any(osc) or np.nanmin(t["frequency_hz"]) > fmax_hz:
            continue
        colour = "tab:red" if t["unstable"] else palette[k % len(palette)]
        ls = "-" if k < len(palette) else "--"
        k += 1
        lw = 2.2 if t["unstable"] else 1.0
        f = np.where(osc, t["frequency_hz"], np.nan)
        z = np.where(osc, t["damping_ratio"], np.nan)
        name = f"{t['id']} {t['label'].replace('_', ' ')}"
        if t["phase"] not in ("none", None):
            name += f" ({t['phase'].replace('_', ' ')})"
        af.plot(v, f, ls, marker="o", ms=2, lw=lw, color=colour, label=name)
        az.plot(v, z, ls, marker="o", ms=2, lw=lw, color=colour)
    az.axhline(0.0, color="black", lw=0.8)
    for u in result["unstable"]:
        lo, hi = u["speed_range_kmh"]
        az.axvspan(lo, u["onset_kmh"] if u["onset_kmh"] else hi, color="tab:red", alpha=0.1)
    af.set_ylabel("natural frequency [Hz]")
    af.set_ylim(0, fmax_hz)
    az.set_ylabel("damping ratio [-]")
    az.set_ylim(-0.2, 1.0)
    az.set_xlabel("speed [km/h]")
    af.grid(True, alpha=0.3)
    az.grid(True, alpha=0.3)
    af.legend(fontsize=7, ncol=1, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    title = "Stability map of the assembled linear system (red: negative damping)"
    if vehicle_name:
        title += f"\n{vehicle_name}"
    fig.suptitle(title)
    fig.subplots_adjust(left=0.07, right=0.72, top=0.9, bottom=0.07, hspace=0.08)
    return save_figure(fig, path)
