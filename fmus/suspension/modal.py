"""Modal analysis of the constrained linear model (seed paper Eq. 8-15).

Coordinate partitioning (Eq. 9-12): ``Phi_q = [Phi_u, Phi_v]`` with the
dependent set ``u`` chosen by column-pivoted QR of ``Phi_q`` (the best
conditioned non-singular ``Phi_u``), ``q = D v``,
``D = [-Phi_u^-1 Phi_v; I]``; reduced matrices ``M_D = D^T M D`` (same for
C, K, f) (Eq. 13) and the eigenproblem ``K_D Psi = M_D Psi w^2`` (Eq. 15).
The null-space method replaces D by an orthonormal basis N of
``null(Phi_q)`` and must give the same eigenvalues.

Damped modes are the complex eigenvalues ``s`` of the first-order form
``x' = [[0, I], [-M_D^-1 K_D, -M_D^-1 C_D]] x``; natural frequency
``|s| / 2 pi``, damping ratio ``-Re(s) / |s|``.

Labels come from the kinetic-energy distribution over bodies and the wheel
motion of each mode; the phase from the projection on the mirror-symmetric
(``in_phase``) and antisymmetric (``out_of_phase``) subspaces, or from the
left/right energy split for local modes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from .multibody import MultibodyError, null_space_basis

__all__ = ["partition", "reduce", "ModalResult", "modal_analysis", "mac",
           "label_mode", "operating_point_of", "assemble_linear"]


def partition(Phi_q):
    """Coordinate partitioning by column-pivoted QR.

    Returns
    -------
    D : ndarray (n, k)
        ``q = D v`` (Eq. 11-12).
    independent : ndarray (k,) of int
        Indices of ``v`` in ``q``.
    dependent : ndarray (m,) of int
        Indices of ``u`` in ``q``.
    """
    m, n = Phi_q.shape
    if m == 0:
        return np.eye(n), np.arange(n), np.arange(0)
    _, R, piv = sla.qr(Phi_q, pivoting=True, mode="economic")
    d = np.abs(np.diag(R))
    rank = int(np.sum(d > 1e-10 * d[0]))
    if rank < m:
        raise MultibodyError(f"constraint Jacobian has rank {rank} < {m} rows (redundant joints)")
    u, v = np.sort(piv[:rank]), np.sort(piv[rank:])
    D = np.zeros((n, n - rank))
    D[v, np.arange(n - rank)] = 1.0
    D[u] = -np.linalg.solve(Phi_q[:, u], Phi_q[:, v])
    return D, v, u


def reduce(asm, method="partition"):
    """Reduced (M_D, C_D, K_D, D) by ``partition`` or ``nullspace``."""
    if method == "partition":
        D = partition(asm.Phi_q)[0]
    elif method == "nullspace":
        D = null_space_basis(asm.Phi_q, asm.M.shape[0])
    else:
        raise ValueError(f"method {method!r}: allowed 'partition', 'nullspace'")
    return D.T @ asm.M @ D, D.T @ asm.C @ D, D.T @ asm.K @ D, D


def mac(A, B):
    """Modal assurance criterion matrix between mode sets (columns)."""
    A = np.asarray(A)
    B = np.asarray(B)
    num = np.abs(A.conj().T @ B) ** 2
    den = np.outer(np.sum(np.abs(A) ** 2, 0), np.sum(np.abs(B) ** 2, 0))
    return num / den


@dataclass
class Mode:
    frequency_hz: float
    damped_frequency_hz: float
    damping_ratio: float
    label: str
    phase: str
    shape: np.ndarray = field(repr=False)  # undamped shape, full coordinates (n,)
    energy: dict = field(repr=False, default_factory=dict)

    def as_dict(self):
        return {"frequency_hz": self.frequency_hz, "damping_ratio": self.damping_ratio,
                "damped_frequency_hz": self.damped_frequency_hz,
                "label": self.label, "phase": self.phase}


@dataclass
class ModalResult:
    modes: list
    D: np.ndarray = field(repr=False)
    method: str = "partition"

    @property
    def frequencies(self):
        return np.array([m.frequency_hz for m in self.modes])

    @property
    def shapes(self):
        return np.column_stack([m.shape for m in self.modes])

    def find(self, label, phase):
        """First mode with ``label`` and ``phase`` (or None)."""
        return next((m for m in self.modes if m.label == label and m.phase == phase), None)


_DIRS = ("x", "y", "z", "roll", "pitch", "yaw")


def operating_point_of(sus):
    """Configuration the linear model is taken at (design or equilibrium)."""
    return getattr(sus, "operating_point", sus.model.ref)


def assemble_linear(sus):
    """The suspension's linear model at its operating point."""
    return sus.assemble() if hasattr(sus, "assemble") else sus.model.assemble()


def label_mode(sus, q, M, S):
    """Label and phase of a mode shape ``q`` (full coordinates).

    Returns (label, phase, energy) with ``energy`` the kinetic-energy share
    per body name.
    """
    mdl = sus.model
    q = np.real(q)
    nb = len(mdl.bodies)
    e = np.array([q[6 * b:6 * b + 6] @ M[6 * b:6 * b + 6, 6 * b:6 * b + 6] @ q[6 * b:6 * b + 6]
                  for b in range(nb)])
    e = e / e.sum()
    energy = {mdl.bodies[b].name: float(e[b]) for b in range(nb)}
    kn = [sus.sides[s].knuckle for s in ("left", "right")]
    group = {"knuckle": sum(e[k] for k in kn),
             "lower_arm": sum(e[sus.sides[s].lower_arm] for s in ("left", "right")),
             "tie_rod": sum(e[sus.sides[s].tie_rod] for s in ("left", "right")),
             "rack": e[sus.rack], "subframe": e[sus.subframe]}
    main = max(group, key=group.get)
    r = sus.vehicle["tire"]["unloaded_radius_m"]
    if main == "knuckle" or group["knuckle"] > 0.4:
        motion = np.zeros(4)
        for s in ("left", "right"):
            si = sus.sides[s]
            w = mdl.marker_jacobian(operating_point_of(sus), si.wheel_centre) @ q
            rot = q[6 * si.knuckle + 3:6 * si.knuckle + 6]
            # wheel-centre x, z; camber = lateral + roll of the wheel about
            # x at the tire radius; steer = yaw at the tire radius.
            motion += np.abs([w[0], w[2], math.hypot(w[1], r * rot[0]), r * rot[2]])
        label = ("wheel_longitudinal", "wheel_hop", "wheel_camber", "steer")[int(np.argmax(motion))]
    elif main == "subframe":
        sb = q[6 * sus.subframe:6 * sus.subframe + 6] * np.array([1, 1, 1, r, r, r])
        label = f"subframe_{_DIRS[int(np.argmax(np.abs(sb)))]}"
    else:
        label = main
    qs = 0.5 * (q + S @ q)
    sym = (qs @ M @ qs) / (q @ M @ q)
    left = sum(e[sus.sides["left"].__dict__[k]] for k in ("knuckle", "lower_arm", "tie_rod"))
    right = sum(e[sus.sides["right"].__dict__[k]] for k in ("knuckle", "lower_arm", "tie_rod"))
    side_share = left / max(left + right, 1e-300)
    if side_share > 0.8:
        phase = "left"
    elif side_share < 0.2:
        phase = "right"
    elif sym > 0.9:
        phase = "in_phase"
    elif sym < 0.1:
        phase = "out_of_phase"
    else:
        phase = "none"
    return label, phase, energy


def modal_analysis(sus, method="partition", asm=None, damped=True):
    """Natural frequencies, damping ratios, shapes and labels.

    Parameters
    ----------
    sus : fmus.suspension.mcpherson.Suspension
    method : {"partition", "nullspace"}
    damped : bool
        Also solve the damped (complex) eigenproblem; modes are matched to
        the undamped ones by MAC.
    """
    asm = assemble_linear(sus) if asm is None else asm
    MD, CD, KD, D = reduce(asm, method)
    w2, Psi = sla.eigh(KD, MD)
    f = np.sqrt(np.clip(w2, 0.0, None)) / (2 * math.pi)
    zeta = np.zeros_like(f)
    fd = f.copy()
    if damped:
        k = KD.shape[0]
        Minv = np.linalg.inv(MD)
        A = np.block([[np.zeros((k, k)), np.eye(k)], [-Minv @ KD, -Minv @ CD]])
        s, X = np.linalg.eig(A)
        up = s.imag >= -1e-9 * np.abs(s).max()
        s, X = s[up], X[:k, up]
        Mm = mac(Psi, X)
        for i in range(len(f)):
            j = int(np.argmax(Mm[i]))
            zeta[i] = -s[j].real / max(abs(s[j]), 1e-300)
            fd[i] = abs(s[j].imag) / (2 * math.pi)
    S = sus.mirror_operator()
    modes = []
    for i in range(len(f)):
        q = D @ Psi[:, i]
        label, phase, energy = label_mode(sus, q, asm.M, S)
        modes.append(Mode(float(f[i]), float(fd[i]), float(zeta[i]), label, phase, q, energy))
    return ModalResult(modes, D, method)
