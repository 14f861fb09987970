"""Transfer paths from a wheel longitudinal force to the steering torque
with python-control.

The assembled LTI system is :func:`orchestrator.analysis.monolithic.linear_system`
at one speed (python-control ``interconnect`` of the rolling suspension,
both linearized tires and the steering column).  The excitation is the
external longitudinal force ``Fx_ext`` of the tire FMUs, which acts at the
wheel centre (positive forward).  Inputs, per newton:

=============  ===========================================================
``left``       +1 N on the left wheel
``right``      +1 N on the right wheel
``in_phase``   +1 N on both wheels
``anti_phase`` +1 N left, -1 N right
=============  ===========================================================

Outputs (:data:`PATH_OUTPUTS`) follow the transmission path of the seed
paper: knuckle fore-aft motion (``suspension.x_*``), lower-arm rotation
about its front bush (``suspension.lower_arm_yaw_*``), tie-rod axial forces
(``suspension.tie_rod_force_*``), the tie rods' lateral forces on the rack
(``rack.tie_rod_force_*``), rack force and motion, steering torque.

Split of the steering torque into tie-rod contributions
-------------------------------------------------------
The steering column is driven by the rack alone, and the rack (a body of
mass ``m_r`` sliding along y; its guide carries no y force) by the two tie
rods and the steering system::

    m_r s^2 Y_r = F_L + F_R + F_rack,    F_rack = G_F(s) Y_r,    T = G_T(s) Y_r

with ``F_L``, ``F_R`` the y forces of the left and right tie rods on the
rack (their inner-joint constraint forces, from the multipliers of Eq. 8 as
:mod:`fmus.suspension.statespace` computes the axial ones), ``G_F``,
``G_T`` the rack force and torsion-bar torque of the steering column per
unit rack displacement (closed form,
:func:`fmus.steering.steering.frequency_response`).  Hence

    T = H_rec(s) (F_L + F_R),    H_rec = G_T / (m_r s^2 - G_F)

and the contributions ``T_L = H_rec F_L``, ``T_R = H_rec F_R``
(``steering.steering_torque[tie_rod_left]`` / ``[tie_rod_right]``) are the
linear superposition of the two tie-rod paths through the same receiver
(rack + column).  They sum to the total exactly only if the model obeys the
rack equilibrium; :func:`transfer_paths` returns the residual
(``split_residual``) and the tests check it.

Evaluation
----------
``H(s) = C (sI - A)^-1 B + D`` is evaluated in modal form from one
eigendecomposition ``A = V diag(lambda) V^-1``:
``H(s) = (C V) diag(1 / (s - lambda)) (V^-1 B) + D``, a single matrix
product for all frequencies (2000 frequencies in a few ms, against about
0.25 s for ``control.frequency_response`` of the same system).  Relative
round-off is about ``cond(V) eps`` (1e-11 here); when ``cond(V)`` exceeds
:data:`MAX_EIGVEC_COND` (a nearly defective A) the evaluation falls back to
``control.frequency_response``.
"""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:  # at run time python-control is imported where it is used
    import control

__all__ = ["INPUTS", "PATH_OUTPUTS", "TransferError", "frequency_response", "transfer_paths",
           "estimate_frf",
           "peak_table", "bode_png", "paths_png", "DEFAULT_FREQUENCIES"]

#: Named inputs -> (weight of tire_left.Fx_ext, weight of tire_right.Fx_ext).
INPUTS = {"left": (1.0, 0.0), "right": (0.0, 1.0), "in_phase": (1.0, 1.0),
          "anti_phase": (1.0, -1.0)}

#: Path outputs: name -> (unit of the FRF, description).  The first three are
#: the steering torque and its tie-rod split.
PATH_OUTPUTS = {
    "steering.steering_torque": ("N.m/N", "torsion-bar (steering) torque"),
    "steering.steering_torque[tie_rod_left]": (
        "N.m/N", "steering-torque contribution of the left tie rod"),
    "steering.steering_torque[tie_rod_right]": (
        "N.m/N", "steering-torque contribution of the right tie rod"),
    "suspension.x_left": ("m/N", "left knuckle (wheel-centre) fore-aft motion"),
    "suspension.x_right": ("m/N", "right knuckle (wheel-centre) fore-aft motion"),
    "suspension.lower_arm_yaw_left": ("rad/N", "left lower-arm yaw (about its front bush)"),
    "suspension.lower_arm_yaw_right": ("rad/N", "right lower-arm yaw (about its front bush)"),
    "suspension.tie_rod_force_left": ("N/N", "left tie-rod axial force, tension positive"),
    "suspension.tie_rod_force_right": ("N/N", "right tie-rod axial force, tension positive"),
    "rack.tie_rod_force_left": ("N/N", "lateral (+y) force of the left tie rod on the rack"),
    "rack.tie_rod_force_right": ("N/N", "lateral (+y) force of the right tie rod on the rack"),
    "suspension.rack_y": ("m/N", "rack displacement, +y"),
    "suspension.F_rack": ("N/N", "force of the steering gear on the rack, +y"),
}

#: Model outputs requested from :func:`orchestrator.analysis.monolithic.linear_system`.
_MODEL_OUTPUTS = [n for n in PATH_OUTPUTS if n.split(".")[0] in ("steering", "suspension")
                  and "[" not in n]
_SUS_INPUT_SOURCES = ([f"tire_{s}.{f}" for s in ("left", "right")
                       for f in ("Fx", "Fy", "Fz", "Mx", "My", "Mz")] + ["suspension.F_rack"])

#: Above this eigenvector condition number the modal evaluation is not
#: trusted and ``control.frequency_response`` is used.
MAX_EIGVEC_COND = 1e8

DEFAULT_FREQUENCIES = (1.0, 50.0, 2000)  # fmin [Hz], fmax [Hz], points


class TransferError(ValueError):
    """Bad transfer-path request (speed, frequencies)."""


def frequency_response(sys: control.StateSpace, f_hz: ArrayLike,
                       method: str = "auto") -> np.ndarray:
    """``H(j 2 pi f)`` of a python-control ``StateSpace``.

    Parameters
    ----------
    sys : control.StateSpace
    f_hz : array_like
        Frequencies [Hz] (0 allowed if A is not singular).
    method : {"auto", "modal", "control"}
        ``modal``: one eigendecomposition (see the module docstring);
        ``control``: ``control.frequency_response``; ``auto``: modal unless
        the eigenvectors are ill-conditioned.

    Returns
    -------
    ndarray (n_outputs, n_inputs, n_f), complex
    """
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    if method not in ("auto", "modal", "control"):
        raise ValueError(f"method {method!r}: allowed 'auto', 'modal', 'control'")
    s = 2j * math.pi * f
    if method != "control":
        lam, V = np.linalg.eig(A)
        if method == "modal" or np.linalg.cond(V) < MAX_EIGVEC_COND:
            CV = C @ V                        # (o, k)
            VB = np.linalg.solve(V, B)        # (k, i)
            G = 1.0 / (s[None, :] - lam[:, None])  # (k, f)
            W = (CV[:, :, None] * VB[None, :, :]).transpose(1, 0, 2).reshape(len(lam), -1)
            H = (W.T @ G).reshape(C.shape[0], B.shape[1], len(f))
            H = H + D[:, :, None]
            if method == "modal" or np.all(np.isfinite(H)):
                return H
    import control

    resp = control.frequency_response(sys, 2 * math.pi * f, squeeze=False)
    return np.asarray(resp.complex).reshape(C.shape[0], B.shape[1], len(f))


def _rack_force_rows(sus):
    """Rows giving the y force of each tie rod on the rack from the
    suspension state ``x`` and input ``u``: ``F = Cx x + Du u``
    (2 x 46, 2 x 13), from the inner-joint multipliers
    ``lambda = pinv(Phi_q^T) (F u - M D v'' - C D v' - K D v)``, the same
    formula as :func:`fmus.suspension.statespace.state_space_matrices`."""
    from fmus.suspension.modal import partition
    from fmus.suspension.statespace import input_map, state_space_matrices

    asm = sus.assemble()
    ss = state_space_matrices(sus, asm)
    Dm = partition(asm.Phi_q)[0]
    n, k = Dm.shape
    Pq = np.hstack([Dm, np.zeros((n, k))])
    Pv = np.hstack([np.zeros((n, k)), Dm])
    P = np.linalg.pinv(asm.Phi_q.T)
    lam_x = P @ (-asm.M @ Dm @ ss.A[k:] - asm.C @ Pv - asm.K @ Pq)
    lam_u = P @ (input_map(sus) - asm.M @ Dm @ ss.B[k:])
    ry = 6 * sus.rack + 1
    Cx, Du = [], []
    for side in ("left", "right"):
        rows = asm.joint_rows[f"tie_rod_inner_{side}"]
        # Generalized force of the joint on the rack's y: -Phi_q[rows, ry] . lambda.
        g = -asm.Phi_q[rows, ry]
        Cx.append(g @ lam_x[rows])
        Du.append(g @ lam_u[rows])
    return np.array(Cx), np.array(Du), ss, float(asm.M[ry, ry])


_RACK_CACHE = {}


def _cached_rack_force_rows(vehicle, build_suspension):
    """:func:`_rack_force_rows` of the rolling suspension, cached per data
    set content (speed-independent; saves a model build per call)."""
    import json

    key = "default" if vehicle is None else json.dumps(vehicle, sort_keys=True, default=str)
    hit = _RACK_CACHE.get(key)
    if hit is None:
        hit = _rack_force_rows(build_suspension(vehicle, "rolling"))
        if len(_RACK_CACHE) >= 8:
            _RACK_CACHE.pop(next(iter(_RACK_CACHE)))
        _RACK_CACHE[key] = hit
    return hit


def _steering_params(vehicle, case):
    """The whole column's parameters: the upper column from the Steering
    FMU's parameters, the gear below the torsion bar from the
    Suspension's."""
    from fmus.steering import steering as steering_physics
    from fmus.steering.interface import PARAMETER_FIELDS
    from fmus.suspension.interface import GEAR_FIELDS
    from orchestrator.shimmy.parameters import component_parameters

    sp = component_parameters("Steering", vehicle, case.get("steering", {}))
    gp = component_parameters("Suspension", vehicle, case.get("suspension", {}))
    return steering_physics.SteeringParameters(
        **{f: sp[n] for n, f in PARAMETER_FIELDS.items()},
        **{f: gp[n] for n, f in GEAR_FIELDS.items()})


def _check_request(speed_kmh, f_hz):
    try:
        v = float(speed_kmh)
    except (TypeError, ValueError):
        raise TransferError(f"speed = {speed_kmh!r} km/h: allowed a number > 0") from None
    if not (math.isfinite(v) and v > 0):
        raise TransferError(f"speed = {speed_kmh!r} km/h: allowed > 0 (the rolling tire "
                            "has no slip damping at standstill)")
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    if f.ndim != 1 or f.size < 1 or not np.all(np.isfinite(f)) or np.any(f < 0):
        raise TransferError("frequencies: allowed finite values >= 0 Hz")
    return v, f


def transfer_paths(vehicle: dict | None = None, speed_kmh: float = 120.0,
                   f_hz: ArrayLike | None = None, case: dict | None = None,
                   method: str = "auto") -> dict:
    """Frequency responses from wheel longitudinal force to the steering
    torque and along the transmission path.

    Parameters
    ----------
    vehicle : dict, optional
        Vehicle data set (default: shipped).
    speed_kmh : float
        Vehicle speed [km/h], > 0.
    f_hz : array_like, optional
        Frequencies [Hz] (default ``np.linspace(1, 50, 2000)``).
    case : dict, optional
        Instance -> parameters (:func:`orchestrator.system.case_parameters`);
        only the tire and steering parameters matter (the FRF is
        independent of road and unbalance).

    Returns
    -------
    dict
        ``speed_kmh``, ``f_hz`` (n_f,), ``inputs`` (names of :data:`INPUTS`),
        ``outputs`` (names of :data:`PATH_OUTPUTS`), ``units``,
        ``H``: {input: {output: complex ndarray (n_f,)}},
        ``receiver``: ``H_rec`` [N m/N] (steering torque per net tie-rod
        force on the rack), ``split_residual``: max over inputs and
        frequencies of ``|T_L + T_R - T|`` relative to the largest of
        ``max |T|, max |T_L|, max |T_R|``, ``peaks``:
        :func:`peak_table`, ``system``: the python-control StateSpace
        (inputs ``tire_left:Fx_ext``, ``tire_right:Fx_ext``).
    """
    from orchestrator.shimmy.system import case_parameters

    if f_hz is None:
        f_hz = np.linspace(*DEFAULT_FREQUENCIES)
    v_kmh, f = _check_request(speed_kmh, f_hz)
    case = case_parameters(speed_kmh=v_kmh) if case is None else case
    sys, m_rack = _path_system(vehicle, case, v_kmh)
    Hm = frequency_response(sys, f, method=method)  # (o, 2, f)
    h_rec = _receiver(vehicle, case, f, m_rack)
    H, residual = _input_paths(Hm, h_rec)
    result = {"speed_kmh": v_kmh, "f_hz": f, "inputs": list(INPUTS),
              "outputs": list(PATH_OUTPUTS),
              "units": {n: u for n, (u, _) in PATH_OUTPUTS.items()},
              "H": H, "receiver": h_rec, "split_residual": residual,
              "rack_mass_kg": m_rack, "system": sys}
    result["peaks"] = peak_table(result)
    return result


def _path_system(vehicle: dict | None, case: dict, v_kmh: float) -> tuple:
    """The closed loop at ``v_kmh`` [km/h] from the two tires' ``Fx_ext``
    to :data:`_MODEL_OUTPUTS` and the rack-side tie-rod forces [N], with
    the rack mass [kg]."""
    import control

    from fmus.suspension.mcpherson import build_suspension
    from fmus.suspension.statespace import output_names
    from orchestrator.analysis.monolithic import label, linear_system

    requested = list(dict.fromkeys(_MODEL_OUTPUTS + _SUS_INPUT_SOURCES))
    full = linear_system(vehicle, case, speed=v_kmh / 3.6, outputs=requested)
    iu = [full.input_labels.index(label(f"tire_{s}.Fx_ext")) for s in ("left", "right")]
    A, B, C, D = (np.asarray(m) for m in (full.A, full.B[:, iu], full.C, full.D[:, iu]))
    n_model = len(_MODEL_OUTPUTS)

    # Rack-side tie-rod forces from the suspension state (the first states
    # of the interconnection) and the suspension inputs (closed-loop outputs).
    Cx, Du, sus_ss, m_rack = _cached_rack_force_rows(vehicle, build_suspension)
    ns = sus_ss.A.shape[0]
    _check_state_order(C[:n_model], sus_ss, output_names())
    src = [requested.index(n) for n in _SUS_INPUT_SOURCES]
    Cu, Dd = C[src], D[src]
    Cr = np.hstack([Cx, np.zeros((2, A.shape[0] - ns))]) + Du @ Cu
    Dr = Du @ Dd
    sys = control.ss(A, B, np.vstack([C[:n_model], Cr]), np.vstack([D[:n_model], Dr]),
                     inputs=[label("tire_left.Fx_ext"), label("tire_right.Fx_ext")],
                     outputs=[label(n) for n in _MODEL_OUTPUTS]
                     + [label("rack.tie_rod_force_left"), label("rack.tie_rod_force_right")],
                     name="transfer_paths")
    return sys, m_rack


def _receiver(vehicle: dict | None, case: dict, f: np.ndarray, m_rack: float) -> np.ndarray:
    """Receiver FRF ``H_rec = G_T / (m_r s^2 - G_F)`` [N m/N] at ``f`` [Hz]:
    steering torque per net tie-rod force on the rack of mass ``m_rack`` [kg]."""
    from fmus.steering.steering import frequency_response as steering_fr

    # Hands-off, both G_T and m_r s^2 - G_F vanish at 0 Hz:
    # there it takes its (finite) limit, evaluated at 1 uHz.
    f_rec = np.where(f > 0, f, 1e-6)
    g = steering_fr(_steering_params(vehicle, case), f_rec)
    s = 2j * math.pi * f_rec
    return g["steering_torque"] / (m_rack * s * s - g["F_rack"])


def _input_paths(Hm: np.ndarray, h_rec: np.ndarray) -> tuple[dict, float]:
    """Per input of :data:`INPUTS`, the :data:`PATH_OUTPUTS` FRFs (with the
    steering torque split over the two tie rods through ``h_rec``) and the
    largest relative split residual ``|T_L + T_R - T|``."""
    names = _MODEL_OUTPUTS + ["rack.tie_rod_force_left", "rack.tie_rod_force_right"]
    col = {n: i for i, n in enumerate(names)}
    H, residual = {}, 0.0
    for name, (wl, wr) in INPUTS.items():
        h = {n: wl * Hm[i, 0] + wr * Hm[i, 1] for n, i in col.items()}
        h["steering.steering_torque[tie_rod_left]"] = h_rec * h["rack.tie_rod_force_left"]
        h["steering.steering_torque[tie_rod_right]"] = h_rec * h["rack.tie_rod_force_right"]
        T = h["steering.steering_torque"]
        TL = h["steering.steering_torque[tie_rod_left]"]
        TR = h["steering.steering_torque[tie_rod_right]"]
        # Relative to the largest part (in phase the total is ~0 by symmetry
        # while the two contributions cancel).
        scale = max(np.nanmax(np.abs(T)), np.nanmax(np.abs(TL)), np.nanmax(np.abs(TR)))
        if scale > 0:
            residual = max(residual, float(np.nanmax(np.abs(TL + TR - T))) / scale)
        H[name] = {n: h[n] for n in PATH_OUTPUTS}
    return H, residual


def _check_state_order(C_model, sus_ss, sus_outputs):
    """The interconnection must keep the suspension states first, in their
    own order (python-control stacks subsystem states in list order):
    its no-feedthrough position outputs must read exactly those states."""
    ns = sus_ss.A.shape[0]
    for i, name in enumerate(_MODEL_OUTPUTS):
        inst, var = name.split(".", 1)
        if inst != "suspension" or not var.startswith("x_"):
            continue
        row = sus_ss.C[sus_outputs.index(var)]
        ok = (np.allclose(C_model[i, :ns], row, rtol=1e-9, atol=1e-12 * np.abs(row).max())
              and np.allclose(C_model[i, ns:], 0.0, atol=1e-12 * np.abs(row).max()))
        if not ok:
            raise RuntimeError("linear_system no longer stacks the suspension states first; "
                               "orchestrator.analysis.transfer needs updating")


def peak_table(result: dict) -> list[dict]:
    """One row per (input, output): the grid point of largest magnitude.

    Returns a list of dicts ``input, output, unit, peak_frequency_hz,
    peak_magnitude, peak_phase_deg, at_band_edge`` (True when the maximum
    is at the first or last frequency, i.e. no resonance peak in the band).
    """
    f = result["f_hz"]
    rows = []
    for inp in result["inputs"]:
        for out in result["outputs"]:
            h = result["H"][inp][out]
            mag = np.abs(h)
            if not np.any(np.isfinite(mag)):
                continue
            i = int(np.nanargmax(mag))
            rows.append({"input": inp, "output": out, "unit": result["units"][out],
                         "peak_frequency_hz": float(f[i]), "peak_magnitude": float(mag[i]),
                         "peak_phase_deg": float(np.degrees(np.angle(h[i]))),
                         "at_band_edge": bool(len(f) > 1 and i in (0, len(f) - 1))})
    return rows


def bode_png(result: dict, path: str | os.PathLike, vehicle_name: str | None = None) -> str:
    """Bode plot of the steering torque per input (solid) with its left and
    right tie-rod contributions (dashed, dotted); returns the path."""
    from matplotlib.figure import Figure

    from orchestrator.report.plots import save_figure

    f = result["f_hz"]
    fig = Figure(figsize=(11, 7.5))
    axes = fig.subplots(2, 4, sharex=True, squeeze=False)
    colours = {"steering.steering_torque": "black",
               "steering.steering_torque[tie_rod_left]": "tab:blue",
               "steering.steering_torque[tie_rod_right]": "tab:red"}
    styles = {"steering.steering_torque": "-", "steering.steering_torque[tie_rod_left]": "--",
              "steering.steering_torque[tie_rod_right]": ":"}
    legend = {"steering.steering_torque": "total", "steering.steering_torque[tie_rod_left]":
              "left tie rod", "steering.steering_torque[tie_rod_right]": "right tie rod"}
    for j, inp in enumerate(result["inputs"]):
        am, ap = axes[0, j], axes[1, j]
        top = max(np.nanmax(np.abs(result["H"][inp][o])) for o in colours)
        for out in colours:
            h = result["H"][inp][out]
            am.semilogy(f, np.abs(h), styles[out], color=colours[out], lw=1.2, label=legend[out])
            # No phase where the response is numerically zero (the in-phase
            # total vanishes by symmetry).
            ph = np.where(np.abs(h) > 1e-6 * top, np.degrees(np.angle(h)), np.nan)
            ph[1:][np.abs(np.diff(ph)) > 180.0] = np.nan  # no vertical line at a wrap
            ap.plot(f, ph, styles[out], color=colours[out], lw=1.0)
        if top > 0:
            am.set_ylim(top * 1e-3, top * 2.0)
        am.set_title(inp.replace("_", "-"))
        am.grid(True, alpha=0.3)
        ap.grid(True, alpha=0.3)
        ap.set_ylim(-180, 180)
        ap.set_yticks(range(-180, 181, 90))
        ap.set_xlabel("frequency [Hz]")
    axes[0, 0].set_ylabel("|steering torque / Fx| [N m/N]")
    axes[1, 0].set_ylabel("phase [deg]")
    axes[0, 0].legend(fontsize=8)
    title = f"Wheel longitudinal force -> steering torque, {result['speed_kmh']:g} km/h"
    if vehicle_name:
        title += f" ({vehicle_name})"
    fig.suptitle(title)
    fig.subplots_adjust(left=0.08, right=0.98, top=0.9, bottom=0.08, wspace=0.3, hspace=0.08)
    return save_figure(fig, path)


def paths_png(result: dict, path: str | os.PathLike, vehicle_name: str | None = None) -> str:
    """Magnitudes of the intermediate path variables, one panel per input,
    each normalised to its own maximum (units differ); returns the path."""
    from matplotlib.figure import Figure

    from orchestrator.report.plots import save_figure

    f = result["f_hz"]
    fig = Figure(figsize=(11, 7.5))
    axes = fig.subplots(2, 2, sharex=True, squeeze=False).ravel()
    outs = [o for o in result["outputs"] if "[" not in o]
    for ax, inp in zip(axes, result["inputs"]):
        for out in outs:
            m = np.abs(result["H"][inp][out])
            top = np.nanmax(m)
            if top > 0:
                ax.semilogy(f, m / top, lw=1.0, label=out)
        ax.set_title(inp.replace("_", "-"))
        ax.set_ylim(1e-3, 1.5)
        ax.grid(True, alpha=0.3)
    for ax in axes[2:]:
        ax.set_xlabel("frequency [Hz]")
    axes[0].set_ylabel("|H| / max |H|")
    axes[2].set_ylabel("|H| / max |H|")
    axes[1].legend(fontsize=7, loc="lower left")
    title = f"Transfer-path variables per unit wheel Fx, {result['speed_kmh']:g} km/h"
    if vehicle_name:
        title += f" ({vehicle_name})"
    fig.suptitle(title)
    fig.subplots_adjust(left=0.08, right=0.98, top=0.92, bottom=0.08, wspace=0.15,
                        hspace=0.12)
    return save_figure(fig, path)


def estimate_frf(t: ArrayLike, u: ArrayLike, y: ArrayLike, nperseg: int | None = None,
                 window: str = "hann", overlap: float = 0.5,
                 detrend: str = "constant") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """H1 estimate of the frequency response from input ``u`` to output(s)
    ``y`` sampled at times ``t`` (uniform): ``H1 = S_uy / S_uu`` and the
    ordinary coherence ``|S_uy|^2 / (S_uu S_yy)``, by Welch averaging
    (``scipy.signal.csd`` / ``welch``).  Works for any simulation (the
    monolithic reference, the co-simulation master, measured data).

    Parameters
    ----------
    t : array_like (n,)
        Sample times [s], uniformly spaced.
    u : array_like (n,)
        Input signal.
    y : array_like (n,) or (n_out, n)
        Output signal(s).
    nperseg : int, optional
        Segment length (default: ``n // 16``, at least 256).

    Returns
    -------
    f : ndarray (n_f,)
        Frequencies [Hz].
    H : ndarray (n_f,) or (n_out, n_f), complex
    coherence : ndarray like ``H``, real in [0, 1]
    """
    from scipy import signal

    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or u.shape != t.shape or y.shape[-1] != t.size:
        raise ValueError("estimate_frf: t, u and the last axis of y must have one length")
    dt = np.diff(t)
    if t.size < 16 or not np.allclose(dt, dt[0], rtol=1e-6, atol=0):
        raise ValueError("estimate_frf: needs at least 16 uniformly spaced samples")
    fs = 1.0 / dt[0]
    if nperseg is None:
        nperseg = max(256, t.size // 16)
    nperseg = min(int(nperseg), t.size)
    kw = dict(fs=fs, window=window, nperseg=nperseg, noverlap=int(overlap * nperseg),
              detrend=detrend)
    f, Suu = signal.welch(u, **kw)
    _, Suy = signal.csd(u, y, axis=-1, **kw)   # conj(U) Y
    _, Syy = signal.welch(y, axis=-1, **kw)
    with np.errstate(divide="ignore", invalid="ignore"):
        H = Suy / Suu
        coh = np.abs(Suy) ** 2 / (Suu * Syy)
    return f, H, np.clip(np.nan_to_num(coh), 0.0, 1.0)
