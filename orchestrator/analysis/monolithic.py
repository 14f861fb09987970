"""Monolithic reference: the same component physics as the FMUs, assembled
into one LTI system with python-control ``interconnect``.

Components (all linear, at a constant speed V):

* suspension: Eq. 13 state space, rolling condition
  (:func:`fmus.suspension.statespace.state_space_matrices`), with the
  steering gear below the torsion bar on its rack
  (:func:`fmus.suspension.steering_gear.with_steering_gear`);
* tire_left, tire_right: :func:`fmus.tire.tire.linearize` at V;
* steering: the upper column,
  :func:`fmus.steering.steering.upper_state_space`.

Connections are those of :func:`orchestrator.system.shimmy_system`
(wheel-centre motion to the tires, tire forces to the suspension,
lower-column angle and rate to the steering, the torque of the torsion bar
and the EPS back).  Named exogenous inputs:
``road.z_left``, ``road.zdot_left`` (and right), per tire ``Fx_ext`` and the
unbalance signals ``F_unb_x``, ``F_unb_z``, ``M_unb_x``, ``M_unb_z``,
``F_rfv``.  Outputs are named ``instance.variable`` like the co-simulation
CSV columns (python-control labels use ``instance:variable``, see
:func:`label`, because it does not allow dots).

The time response (:func:`simulate`) is exact for inputs linear between
their samples (first-order hold), the discretization python-control's
``forced_response`` uses.  The exogenous signals are sampled ``substeps``
times per output step h, so their interpolation error is
``(omega h / substeps)^2 / 12`` relative (2e-5 at 17 Hz, 1 ms, 4 substeps),
far below the co-simulation errors it is used to measure.  Over a sub-step
``h_s = h / S``, with ``u`` going linearly from ``u_0`` to ``u_1``,

    [x(h_s); u(h_s); u_1 - u_0] = expm(M) [x_0; u_0; u_1 - u_0],
    M = [[A h_s, B h_s, 0], [0, 0, I], [0, 0, 0]],

gives ``x_1 = Ad x_0 + Bd0 u_0 + Bd1 u_1``.  Composed over the S sub-steps
of an output step (:func:`foh_discretization`),

    x_{k+1} = Phi x_k + sum_{j=0..S} G_j u_{Sk+j},    Phi = Ad^S,
    G_0 = Ad^(S-1) Bd0,   G_j = Ad^(S-j) Bd1 + Ad^(S-1-j) Bd0,   G_S = Bd1,

so the states are needed at the output times only.  :func:`march` runs this
recursion in modal coordinates ``x = V z``, ``z_{k+1} = lambda z_k +
V^-1 g_k`` (one complex recursion per conjugate pair), or on the states
themselves when the eigenvectors are ill-conditioned, in chunks of
vectorized steps (:func:`_scan`), and ``y_k = C x_k + D u_{Sk}``.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from fmus.steering import steering as steering_physics
from fmus.steering.interface import PARAMETER_FIELDS
from fmus.suspension.interface import GEAR_FIELDS
from fmus.suspension.mcpherson import build_suspension
from fmus.suspension.statespace import state_space_matrices
from fmus.suspension.steering_gear import GearParameters, with_steering_gear
from fmus.tire import tire as tire_physics
from orchestrator.analysis.errors import MonolithicError
from orchestrator.shimmy.parameters import component_parameters
from orchestrator.shimmy.system import case_parameters

if TYPE_CHECKING:  # at run time python-control is imported where it is used
    import control

__all__ = ["MonolithicError", "linear_system", "exogenous_signals", "simulate", "SIDES",
           "label", "unlabel", "foh_discretization", "march", "lti_response",
           "MODAL_CONDITION_LIMIT"]

SIDES = ("left", "right")
TIRE_EXOGENOUS = ("Fx_ext",) + tuple(tire_physics.EXOGENOUS)


def _ss(control, A, B, C, D, inputs, outputs, name):
    return control.ss(A, B, C, D, inputs=list(inputs), outputs=list(outputs), name=name)


def _speed(case):
    road = case.get("road", {})
    if road.get("speed_mode", "constant") != "constant":
        raise MonolithicError("the monolithic model is linear at one speed: road.speed_mode "
                              f"= {road.get('speed_mode')!r}, allowed 'constant'")
    return float(road.get("speed", 120 / 3.6))


def _component_systems(control, vehicle: dict | None, case: dict,
                       V: float) -> tuple[list, list[str]]:
    """The components' LTI systems at speed ``V`` [m/s] (suspension with the
    steering gear, the two tires, the upper steering column) and all their
    outputs as ``instance.variable``."""
    gp = component_parameters("Suspension", vehicle, case.get("suspension", {}))
    sus_ss = with_steering_gear(state_space_matrices(build_suspension(vehicle, "rolling")),
                                GearParameters(**{f: gp[n] for n, f in GEAR_FIELDS.items()}))
    systems = [_ss(control, sus_ss.A, sus_ss.B, sus_ss.C, sus_ss.D, sus_ss.inputs,
                   sus_ss.outputs, "suspension")]
    for side in SIDES:
        p = component_parameters("Tire", vehicle, case.get(f"tire_{side}", {}))
        p["side"] = side
        lt = tire_physics.linearize(p, V)
        systems.append(_ss(control, lt.A, lt.B, lt.C, lt.D, lt.inputs, lt.outputs,
                           f"tire_{side}"))
    sp = component_parameters("Steering", vehicle, case.get("steering", {}))
    st = steering_physics.upper_state_space(
        steering_physics.SteeringParameters(**{f: sp[n] for n, f in PARAMETER_FIELDS.items()}))
    systems.append(_ss(control, st.A, st.B, st.C, st.D, st.inputs, st.outputs, "steering"))
    outputs = ([f"suspension.{o}" for o in sus_ss.outputs]
               + [f"tire_{s}.{o}" for s in SIDES for o in tire_physics.LINEAR_OUTPUTS]
               + [f"steering.{o}" for o in st.outputs])
    return systems, outputs


def _connections() -> list[list[str]]:
    """``[input, output]`` pairs of :func:`orchestrator.system.shimmy_system`."""
    conn = []
    for side in SIDES:
        t = f"tire_{side}"
        for o, i in (("x", "x_wc"), ("y", "y_wc"), ("z", "z_wc"), ("vz", "vz_wc"),
                     ("toe", "toe"), ("camber", "camber")):
            conn.append([f"{t}.{i}", f"suspension.{o}_{side}"])
        for f in ("Fx", "Fy", "Fz", "Mx", "My", "Mz"):
            conn.append([f"suspension.{f}_{side}", f"{t}.{f}"])
    conn += [["steering.column_angle", "suspension.column_angle"],
             ["steering.column_rate", "suspension.column_rate"],
             ["suspension.column_torque", "steering.column_torque"]]
    return conn


def _road_name(n: str) -> str:
    """A tire's road input under the road's own name (``road.z_left``...)."""
    inst, var = n.split(".", 1)
    side = inst.split("_")[-1]
    return {"z_road": f"road.z_{side}", "zdot_road": f"road.zdot_{side}"}.get(var, n)


def linear_system(vehicle: dict | None = None, case: dict | None = None,
                  speed: float | None = None,
                  outputs: list[str] | None = None) -> control.StateSpace:
    """The interconnected LTI system of the shimmy case.

    Parameters
    ----------
    vehicle : dict, optional
        Vehicle data set (default: shipped).
    case : dict, optional
        Instance -> parameters, as for the co-simulation
        (:func:`orchestrator.system.case_parameters`).
    speed : float, optional
        Vehicle speed [m/s]; default: the case's road speed.
    outputs : list of str, optional
        Output signals ``instance.variable`` (default: all suspension,
        tire and steering outputs).

    Returns
    -------
    control.StateSpace
    """
    import control

    case = case_parameters() if case is None else case
    V = _speed(case) if speed is None else float(speed)
    if not (math.isfinite(V) and V >= 0):
        raise MonolithicError(f"speed = {V!r} m/s: allowed >= 0")
    systems, all_outputs = _component_systems(control, vehicle, case, V)
    inputs = []
    for side in SIDES:
        t = f"tire_{side}"
        inputs += [f"{t}.z_road", f"{t}.zdot_road"] + [f"{t}.{x}" for x in TIRE_EXOGENOUS]
    outputs = all_outputs if outputs is None else outputs
    with warnings.catch_warnings():
        # Unused tire signals (e.g. steering-wheel angle not fed back) are expected.
        warnings.simplefilter("ignore", UserWarning)
        sys = control.interconnect(systems, connections=_connections(), inplist=inputs,
                                   outlist=list(outputs), name="shimmy")
    # Present the road inputs under the road's own names; python-control
    # forbids "." in signal names: "instance:variable".
    return control.ss(sys.A, sys.B, sys.C, sys.D, inputs=[label(_road_name(n)) for n in inputs],
                      outputs=[label(n) for n in outputs], name="shimmy")


def label(name: str) -> str:
    """python-control signal label of ``instance.variable``."""
    return name.replace(".", ":", 1)


def unlabel(sig: str) -> str:
    """``instance.variable`` of a python-control signal label."""
    return sig.replace(":", ".", 1)


def exogenous_signals(t: ArrayLike, vehicle: dict | None = None,
                      case: dict | None = None) -> dict[str, np.ndarray]:
    """Exogenous inputs of :func:`linear_system` at times ``t`` [s]: road
    heights and rates (from the same road module and parameters as the Road
    FMU) and the tires' unbalance signals."""
    from fmus.road.road import RoadProfile

    case = case_parameters() if case is None else case
    V = _speed(case)
    t = np.asarray(t, dtype=float)
    rp = component_parameters("Road", vehicle, case.get("road", {}))
    road = RoadProfile(rp["road_class"], rp["seed"], rp["profile_length"],
                       rp["profile_spacing"], rp["coherence"], rp["track_width"])
    t0 = t[0]
    z, dz = road.evaluate(rp["start_distance"] + V * (t - t0))
    sig = {"road.z_left": z[:, 0], "road.z_right": z[:, 1],
           "road.zdot_left": dz[:, 0] * V, "road.zdot_right": dz[:, 1] * V}
    for side in SIDES:
        p = component_parameters("Tire", vehicle, case.get(f"tire_{side}", {}))
        p["side"] = side
        ex = tire_physics.unbalance_excitation(p, t - t0, V)
        for name in tire_physics.EXOGENOUS:
            sig[f"tire_{side}.{name}"] = ex[name]
        sig[f"tire_{side}.Fx_ext"] = np.zeros_like(t)
    return sig


#: Largest condition number of the eigenvector matrix for which :func:`march`
#: works in modal coordinates; its rounding error is about this times the
#: machine epsilon (1e6 * 2.2e-16 = 2e-10 relative).  Above it (defective or
#: nearly repeated eigenvalues), the dense chunked recursion is used.
MODAL_CONDITION_LIMIT = 1e6


def foh_discretization(A: np.ndarray, B: np.ndarray, h: float,
                       substeps: int) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretization over one output step of ``substeps`` sub-steps
    with the input linear between samples (first-order hold).

    Parameters
    ----------
    A : ndarray, shape (n, n)
        Continuous state matrix [1/s].
    B : ndarray, shape (n, m)
        Continuous input matrix.
    h : float
        Sub-step, the spacing of the input samples [s].
    substeps : int
        Sub-steps S per output step (>= 1).

    Returns
    -------
    Phi : ndarray, shape (n, n)
        ``Ad^S``, the state transition over one output step.
    Gamma : ndarray, shape (n, (S + 1) m)
        ``[G_0 ... G_S]``, the weights of the input samples ``u_{Sk+j}``
        in ``x_{k+1} = Phi x_k + sum_j G_j u_{Sk+j}``.
    """
    n, m = B.shape
    M = np.zeros((n + 2 * m, n + 2 * m))
    M[:n, :n] = A * h
    M[:n, n:n + m] = B * h
    M[n:n + m, n + m:] = np.eye(m)
    E = scipy.linalg.expm(M)
    Ad, Bd1 = E[:n, :n], E[:n, n + m:]
    Bd0 = E[:n, n:n + m] - Bd1
    S = int(substeps)
    pw = [np.eye(n)]
    for _ in range(S):
        pw.append(Ad @ pw[-1])
    G = [pw[S - 1] @ Bd0]
    G += [pw[S - j] @ Bd1 + pw[S - 1 - j] @ Bd0 for j in range(1, S)]
    G.append(Bd1)
    return pw[S], np.hstack(G)


def _stacked_samples(U: np.ndarray, substeps: int) -> np.ndarray:
    """Row k = ``[u_{Sk}, u_{Sk+1}, ..., u_{Sk+S}]`` for ``k < n`` from the
    ``S n + 1`` samples ``U[:, i]``, matching the blocks of ``Gamma``: a
    strided view of the time-major samples (consecutive rows overlap)."""
    S = int(substeps)
    UT = np.ascontiguousarray(U.T, dtype=float)
    n, m = (UT.shape[0] - 1) // S, UT.shape[1]
    # Strides from the item size: numpy may give a length-1 axis any stride.
    b = UT.itemsize
    return np.lib.stride_tricks.as_strided(UT, shape=(n, (S + 1) * m),
                                           strides=(S * m * b, b), writeable=False)


def _scan(P: np.ndarray, R: np.ndarray) -> np.ndarray:
    """States ``x_0 = 0, ..., x_n`` (rows) of ``x_{k+1} = P x_k + r_k``
    (``R[k] = r_k``).

    ``P`` is a matrix, or a vector for a diagonal one.  The n steps are cut
    into chunks of L ~ sqrt(n): all chunks are marched at once from a zero
    state (L vectorized steps), then the chunk start states ``s_c`` follow
    from the same recursion with ``P^L`` (a recursive call, n / L steps),
    and ``x_{cL+j+1} = P^{j+1} s_c + local_j``.  Every step multiplies by
    ``P`` forwards, so the march is as stable as the plain loop.
    """
    n, p = R.shape
    diag = P.ndim == 1
    L = max(1, int(math.sqrt(n)))
    nc = -(-n // L)
    X = np.zeros((nc * L + 1, p), dtype=np.result_type(P, R))
    X[1:n + 1] = R
    if n <= 32:
        for k in range(1, n + 1):
            X[k] += P * X[k - 1] if diag else P @ X[k - 1]
        return X[:n + 1]
    loc = X[1:].reshape(nc, L, p)  # a view: loc[c, j] = r_{cL+j}, then x_{cL+j+1}
    pw = np.empty((L, p) if diag else (L, p, p), dtype=P.dtype)  # pw[j] = P^(j+1)
    pw[0] = P
    for j in range(1, L):
        loc[:, j] += loc[:, j - 1] * P if diag else loc[:, j - 1] @ P.T
        pw[j] = pw[j - 1] * P if diag else P @ pw[j - 1]
    s = _scan(pw[-1], loc[:, -1])[:nc]  # chunk start states
    for j in range(L):
        loc[:, j] += s * pw[j] if diag else s @ pw[j].T
    return X[:n + 1]


def _modes(Phi: np.ndarray):
    """Eigenvalues, eigenvectors and their weights (2 for one of each
    complex-conjugate pair, 1 for a real one, 0 for the other of a pair) of
    ``Phi``, or None if the eigenvector matrix is too ill-conditioned
    (:data:`MODAL_CONDITION_LIMIT`)."""
    lam, V = np.linalg.eig(Phi)
    if not np.linalg.cond(V) <= MODAL_CONDITION_LIMIT:
        return None
    return lam, V, np.where(lam.imag > 0, 2.0, np.where(lam.imag == 0, 1.0, 0.0))


def march(Phi: np.ndarray, Gamma: np.ndarray, W: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Outputs ``C x_k``, k = 0..N, of ``x_{k+1} = Phi x_k + Gamma w_k``,
    ``x_0 = 0``.

    In modal coordinates ``x = V z`` when the eigenvectors are well
    conditioned (one complex recursion per conjugate pair, the other is its
    conjugate: ``y = Re(sum_i w_i C v_i z_i)``), else on the states.

    Parameters
    ----------
    Phi : ndarray, shape (n, n)
        State transition over one step.
    Gamma : ndarray, shape (n, q)
        Input weights.
    W : ndarray, shape (N, q)
        Inputs, ``W[k] = w_k``.
    C : ndarray, shape (r, n)
        Output matrix.

    Returns
    -------
    ndarray, shape (r, N + 1)
    """
    modes = _modes(Phi)
    if modes is None:
        return C @ _scan(Phi, W @ Gamma.T).T
    lam, V, w = modes
    keep = w > 0
    PT = np.ascontiguousarray(np.linalg.solve(V, Gamma)[keep].T)  # (q, p) complex
    # Real GEMMs on the interleaved (re, im) float views of the complex arrays.
    R = (W @ PT.view(np.float64)).view(np.complex128)
    Z = _scan(lam[keep], R)
    CV = (C @ V[:, keep]) * w[keep]
    M = np.empty((CV.shape[0], 2 * CV.shape[1]))
    M[:, 0::2], M[:, 1::2] = CV.real, -CV.imag
    return M @ Z.view(np.float64).T


def lti_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, U: np.ndarray,
                 h: float, substeps: int) -> np.ndarray:
    """Response from a zero state to inputs linear between their samples,
    at every ``substeps``-th sample.

    Parameters
    ----------
    A, B, C, D : array_like
        Continuous state-space matrices.
    U : ndarray, shape (m, S n + 1)
        Input samples, spaced ``h``.
    h : float
        Input sample spacing [s].
    substeps : int
        Samples S per output step.

    Returns
    -------
    ndarray, shape (r, n + 1)
        Outputs at the samples ``0, S, ..., S n``.
    """
    S = int(substeps)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (A, B, C, D))
    # Inputs that are zero throughout contribute nothing: leave them out.
    active = np.flatnonzero(np.any(U != 0, axis=1))
    Y = D[:, active] @ U[active, ::S]
    if active.size:
        Phi, G = foh_discretization(A, B[:, active], h, S)
        Y += march(Phi, G, _stacked_samples(U[active], S), C)
    return Y


def _positive_integer(x) -> bool:
    if isinstance(x, bool):
        return False
    try:
        return int(x) == x and x >= 1
    except (TypeError, ValueError, OverflowError):
        return False


def simulate(vehicle: dict | None = None, case: dict | None = None, stop_time: float = 10.0,
             step: float = 1e-3, start_time: float = 0.0, substeps: int = 4,
             outputs: list[str] | None = None,
             extra_inputs: Callable[[np.ndarray], dict] | None = None
             ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Simulate the monolithic model on the grid ``t0 + n h``.

    The exogenous signals are sampled ``substeps`` times per step and held
    linear between samples; the integration is exact for that input (see
    the module docstring).

    Parameters
    ----------
    vehicle : dict, optional
        Vehicle data set (default: shipped).
    case : dict, optional
        Instance -> parameters (default: :func:`case_parameters`).
    stop_time, start_time : float
        End and start of the simulation [s].
    step : float
        Output step h [s].
    substeps : int
        Input samples per output step (>= 1).
    outputs : list of str, optional
        Output signals ``instance.variable`` (default: all).
    extra_inputs : callable, optional
        ``f(t) -> dict`` of additional exogenous signals (e.g. an external
        force chirp), added to those of :func:`exogenous_signals`.

    Returns
    -------
    t : ndarray
        Output times [s].
    y : dict
        Output name -> ndarray.
    """
    if not (math.isfinite(step) and step > 0):
        raise MonolithicError(f"step = {step!r} s: allowed > 0")
    if not _positive_integer(substeps):
        raise MonolithicError(f"substeps = {substeps!r}: allowed an integer >= 1")
    S = int(substeps)
    n = int(round((stop_time - start_time) / step))
    if n < 1:
        raise MonolithicError(f"stop_time - start_time = {stop_time - start_time!r} s is "
                              "shorter than one step")
    sys = linear_system(vehicle, case, outputs=outputs)
    tf = start_time + np.arange(n * S + 1) * (step / S)
    sig = exogenous_signals(tf, vehicle, case)
    if extra_inputs is not None:
        for name, val in extra_inputs(tf).items():
            sig[name] = sig[name] + val
    U = np.array([sig[unlabel(name)] for name in sys.input_labels])
    Y = lti_response(sys.A, sys.B, sys.C, sys.D, U, step / S, S)
    t = start_time + np.arange(n + 1) * step
    return t, {unlabel(name): Y[i] for i, name in enumerate(sys.output_labels)}
