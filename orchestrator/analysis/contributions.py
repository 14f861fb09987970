"""Modal contributions: which modes of the rolling system carry a response.

The assembled rolling system (:func:`orchestrator.analysis.monolithic.linear_system`
at a constant speed) is ``x' = A x + B u``, ``y = C x + D u``.  With the
eigendecomposition ``A = V diag(lambda) V^-1`` (right eigenvectors ``v_k``,
left eigenvectors ``w_k^T``, the rows of ``V^-1``), the frequency response
is the sum of the modal terms and the direct term (the modal expansion of
the paper's Eq. 13 state space, extended to the whole interconnection)::

    H(j w) = sum_k (C v_k)(w_k^T B) / (j w - lambda_k) + D

A complex-conjugate pair of eigenvalues is one physical (real) mode; its
contribution is the sum of the two terms.  The contribution of mode ``m``
to an output ``y`` in a band is its share of the output's power
(projection of the modal term on the total response)::

    share_m = Re sum_f conj(H(f)) H_m(f) / sum_f |H(f)|^2

The shares of all modes and the direct term sum to exactly 1 (the terms
sum to ``H``); a share can be negative (a mode that cancels part of the
others).  For the wheel unbalance the input is the rotating force of the
static unbalance, ``F_x = F sin(theta)``, ``F_z = F cos(theta)`` with
``F = m r Omega^2``, at the wheel-order frequency ``Omega = V / r_roll``;
its complex amplitude per unit force is ``H_z - j H_x`` (as in
:func:`orchestrator.studies.runup.linear_order_response`).

Mode labels and phases are those of the stability map
(:func:`orchestrator.analysis.stability.eigen_analysis`), matched by
eigenvalue.
"""

from __future__ import annotations

import math

import numpy as np

# The same trust limit as the transfer paths' modal evaluation (its
# round-off grows with the eigenvector condition number).
from orchestrator.analysis.transfer import MAX_EIGVEC_COND

__all__ = ["ContributionError", "modal_terms", "modal_contributions",
           "unbalance_contributions", "DIRECT"]

#: Name of the direct-feedthrough (``D``) term in the contribution tables.
DIRECT = "direct"



class ContributionError(ValueError):
    """The request cannot be decomposed (bad band, unknown signal, or an
    eigenvector basis too ill-conditioned for a modal expansion)."""


def modal_terms(A, B, C, D, f_hz):
    """Modal terms of ``H(j 2 pi f)``, conjugate pairs merged.

    Parameters
    ----------
    A, B, C, D : array_like
        Real state-space matrices, ``B`` (n, 1) and ``C`` (1, n) for one
        input and one output (combine inputs before, outputs after).
    f_hz : array_like
        Frequencies [Hz].

    Returns
    -------
    eigenvalues : ndarray (m,), complex
        One eigenvalue per real mode (the one with ``Im >= 0``).
    terms : ndarray (m, n_f), complex
        Contribution of each mode to ``H``.
    direct : complex
        The ``D`` term.
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float).reshape(A.shape[0], 1)
    C = np.asarray(C, float).reshape(1, A.shape[0])
    s = 2j * math.pi * np.atleast_1d(np.asarray(f_hz, float))
    lam, V = np.linalg.eig(A)
    cond = np.linalg.cond(V)
    if not np.isfinite(cond) or cond > MAX_EIGVEC_COND:
        raise ContributionError(f"eigenvector condition number {cond:.3g} above "
                                f"{MAX_EIGVEC_COND:g}: no trustworthy modal expansion")
    r = (C @ V)[0] * np.linalg.solve(V, B)[:, 0]  # residues (C v_k)(w_k^T B)
    each = r[:, None] / (s[None, :] - lam[:, None])
    tol = 1e-9 * max(np.abs(lam).max(), 1.0)
    upper = np.flatnonzero(lam.imag > tol)
    real = np.flatnonzero(np.abs(lam.imag) <= tol)
    used = np.zeros(len(lam), bool)
    keep, terms = [], []
    for i in upper:
        # the conjugate partner: the unused eigenvalue closest to conj(lambda_i)
        cand = np.flatnonzero(~used & (lam.imag < -tol))
        j = cand[np.argmin(np.abs(lam[cand] - np.conj(lam[i])))]
        used[[i, j]] = True
        keep.append(lam[i])
        terms.append(each[i] + each[j])
    for i in real:
        used[i] = True
        keep.append(lam[i])
        terms.append(each[i])
    if not used.all():
        raise ContributionError("unpaired complex eigenvalues (A is not real?)")
    order = np.argsort(np.abs(np.asarray(keep)), kind="stable")
    return (np.asarray(keep)[order], np.asarray(terms)[order],
            complex(np.asarray(D, float).reshape(-1)[0]))


def _shares(total, terms, direct):
    power = float(np.sum(np.abs(total) ** 2))
    if not power > 0:
        raise ContributionError("the response is zero in the band: no shares")
    modal = np.real(np.sum(np.conj(total)[None, :] * terms, axis=1)) / power
    d = float(np.real(np.sum(np.conj(total) * direct))) / power
    return modal, d


def _labels(vehicle, speed_kmh, eigenvalues):
    from orchestrator.analysis.stability import eigen_analysis

    modes = eigen_analysis(vehicle, speed_kmh)["modes"]
    lam = np.array([m["eigenvalue"] for m in modes])
    out = []
    for e in eigenvalues:
        k = int(np.argmin(np.abs(lam - e)))
        out.append((modes[k]["label"], modes[k]["phase"]))
    return out


def _table(vehicle, speed_kmh, eigenvalues, modal, direct, terms, f):
    rows = []
    for (lbl, phase), e, sh, h in zip(_labels(vehicle, speed_kmh, eigenvalues), eigenvalues,
                                      modal, terms):
        mag = abs(e)
        rows.append({"label": lbl, "phase": phase, "eigenvalue": complex(e),
                     "frequency_hz": mag / (2 * math.pi),
                     "damping_ratio": float(-e.real / mag) if mag > 0 else 0.0,
                     "share": float(sh), "peak_magnitude": float(np.abs(h).max()),
                     "term": h})
    rows.sort(key=lambda r: -abs(r["share"]))
    return {"modes": rows, "direct_share": direct, "f_hz": f}


def _check_band(band_hz, points):
    lo, hi = (float(x) for x in band_hz)
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo < hi <= 1e4):
        raise ContributionError(f"band_hz = {band_hz!r}: allowed 0 <= low < high <= 1e4 Hz")
    if not 2 <= int(points) <= 100_000:
        raise ContributionError(f"points = {points!r}: allowed 2 .. 100000")
    return np.linspace(lo, hi, int(points))


def modal_contributions(vehicle=None, speed_kmh: float = 110.0,
                        output: str = "steering.steering_torque",
                        input_weights: dict | None = None, band_hz=(13.0, 18.0),
                        points: int = 501) -> dict:
    """Contribution of each rolling mode to a frequency response in a band.

    Parameters
    ----------
    vehicle : dict, optional
        Vehicle data set (default: shipped).
    speed_kmh : float
        Vehicle speed [km/h].
    output : str
        Output ``instance.variable`` of the monolithic model.
    input_weights : dict, optional
        Input ``instance.variable`` -> weight; the response is to the
        weighted sum (default ``{"tire_left.Fx_ext": 1.0}``: the left wheel
        longitudinal force [N]).
    band_hz : (float, float)
        Band [Hz] over which the shares are computed.
    points : int
        Frequencies in the band (uniform).

    Returns
    -------
    dict
        ``speed_kmh``, ``output``, ``inputs``, ``band_hz``, ``f_hz``,
        ``total`` (complex, n_f), ``modes`` (list sorted by ``|share|``:
        ``label``, ``phase``, ``eigenvalue``, ``frequency_hz``,
        ``damping_ratio``, ``share``, ``peak_magnitude``, ``term``),
        ``direct_share``.
    """
    from orchestrator.analysis.monolithic import label, linear_system
    from orchestrator.shimmy.system import case_parameters

    f = _check_band(band_hz, points)
    weights = {"tire_left.Fx_ext": 1.0} if input_weights is None else dict(input_weights)
    sys = linear_system(vehicle, case_parameters(speed_kmh=speed_kmh), speed=speed_kmh / 3.6,
                        outputs=[output])
    cols = []
    for name in weights:
        if label(name) not in sys.input_labels:
            raise ContributionError(f"input {name!r} is not an input of the monolithic model")
        cols.append(sys.input_labels.index(label(name)))
    w = np.array([weights[n] for n in weights], float)
    B = np.asarray(sys.B)[:, cols] @ w
    D = np.asarray(sys.D)[:, cols] @ w
    lam, terms, direct = modal_terms(sys.A, B, sys.C, D, f)
    total = terms.sum(axis=0) + direct
    modal, d = _shares(total, terms, direct)
    out = _table(vehicle, speed_kmh, lam, modal, d, terms, f)
    out.update({"speed_kmh": float(speed_kmh), "output": output, "inputs": weights,
                "band_hz": [float(band_hz[0]), float(band_hz[1])], "total": total})
    return out


def unbalance_contributions(vehicle=None, speed_kmh: float = 107.7,
                            output: str = "steering.steering_wheel_acceleration",
                            side: str = "left") -> dict:
    """Contribution of each rolling mode to the wheel-order response to a
    static unbalance at one speed (the run-up's excitation).

    The response per unit rotating force is ``H_z - j H_x`` at the wheel
    order ``Omega = V / r_roll``; ``share`` is each mode's projection on
    it (the band is the single wheel-order frequency).

    Returns
    -------
    dict
        As :func:`modal_contributions`, with ``frequency_hz`` the wheel
        order [Hz] and ``total`` the response [output unit per N].
    """
    from orchestrator.analysis.monolithic import label, linear_system
    from orchestrator.shimmy.parameters import component_parameters
    from orchestrator.shimmy.system import case_parameters

    if side not in ("left", "right"):
        raise ContributionError(f"side = {side!r}: allowed 'left' or 'right'")
    v = float(speed_kmh) / 3.6
    if not (math.isfinite(v) and v > 0 and speed_kmh <= 400.0):
        raise ContributionError(f"speed_kmh = {speed_kmh!r}: allowed > 0 and <= 400 km/h")
    r_roll = float(component_parameters("Tire", vehicle)["tire.rolling_radius_m"])
    f = np.array([v / r_roll / (2 * math.pi)])
    sys = linear_system(vehicle, case_parameters(speed_kmh, "none", 0.0), speed=v,
                        outputs=[output])
    ix, iz = (sys.input_labels.index(label(f"tire_{side}.{n}")) for n in ("F_unb_x", "F_unb_z"))
    Bd = np.asarray(sys.B)
    Dd = np.asarray(sys.D)
    terms = {}
    for key, i in (("x", ix), ("z", iz)):
        terms[key] = modal_terms(sys.A, Bd[:, i], sys.C, Dd[:, i], f)
    lam, tx, dx = terms["x"]
    lam_z, tz, dz = terms["z"]
    if not np.allclose(lam, lam_z, rtol=0, atol=1e-9 * np.abs(lam).max()):
        raise ContributionError("mode order differs between the two unbalance inputs")
    t = tz - 1j * tx
    direct = dz - 1j * dx
    total = t.sum(axis=0) + direct
    modal, d = _shares(total, t, direct)
    out = _table(vehicle, speed_kmh, lam, modal, d, t, f)
    out.update({"speed_kmh": float(speed_kmh), "output": output,
                "inputs": {f"tire_{side}.F_unb_z": 1.0, f"tire_{side}.F_unb_x": -1j},
                "frequency_hz": float(f[0]), "total": total})
    return out
