"""Modal analysis of the 48-coordinate McPherson model (seed paper Eq. 9-15).

Independent truth used here: the two reduction methods (coordinate
partitioning and null space) must agree because both are exact
parametrizations of the same constraint tangent space; the model is built
from left-side data mirrored to the right, so it must commute with the
mirror operator; the MAC is a normalized squared cosine with known algebraic
properties; proportional (Rayleigh) damping has closed-form complex
eigenvalues; light damping obeys first-order perturbation theory.

The calibrated Table-1 frequencies are tested elsewhere (by the lead):
nothing here depends on the particular values in the shipped data set.
"""

import math

import numpy as np
import pytest
import scipy.linalg as sla
from numpy.testing import assert_allclose

from fmus.suspension.mcpherson import build_suspension
from fmus.suspension.modal import mac, modal_analysis, partition, reduce
from fmus.suspension.multibody import Assembly, null_space_basis

CONDITIONS = ("standing", "rolling", "spmd")
N_CONSTRAINTS = {"standing": 25, "rolling": 25, "spmd": 26}  # spmd: rack locked (fixed, 6 eq.)


@pytest.fixture(scope="module", params=CONDITIONS)
def case(request):
    sus = build_suspension(condition=request.param)
    return request.param, sus, sus.model.assemble()


@pytest.fixture(scope="module")
def standing():
    sus = build_suspension(condition="standing")
    return sus, sus.model.assemble()


def with_damping(asm, C):
    return Assembly(asm.M, C, asm.K, asm.Phi_q, asm.joint_rows)


# ------------------------------------------------ sizes and reduction
def test_coordinate_and_constraint_counts(case):
    cond, sus, asm = case
    m = N_CONSTRAINTS[cond]
    assert sus.model.n == 48 and len(sus.model.bodies) == 8
    assert asm.Phi_q.shape == (m, 48)
    assert np.linalg.matrix_rank(asm.Phi_q) == m  # no redundant joint
    D, v, u = partition(asm.Phi_q)
    assert D.shape == (48, 48 - m) and len(v) == 48 - m and len(u) == m
    assert null_space_basis(asm.Phi_q, 48).shape == (48, 48 - m)
    if cond != "spmd":
        assert D.shape[1] == 23


def test_partition_is_a_valid_parametrization(case):
    _, _, asm = case
    D, v, u = partition(asm.Phi_q)
    # Phi_q D = 0 (D lies in the null space); D[v] = I (v are the independent
    # coordinates); the dependent block chosen by pivoted QR is well conditioned.
    assert_allclose(asm.Phi_q @ D, 0.0, atol=1e-10 * np.abs(asm.Phi_q).max() * np.abs(D).max())
    assert_allclose(D[v], np.eye(len(v)), atol=0)
    assert np.linalg.cond(asm.Phi_q[:, u]) < 1e6
    N = null_space_basis(asm.Phi_q, 48)
    assert_allclose(N.T @ N, np.eye(N.shape[1]), atol=1e-12)
    # Same subspace: projecting D onto span(N) leaves it unchanged.
    assert_allclose(N @ (N.T @ D), D, atol=1e-10 * np.abs(D).max())


def test_nullspace_and_partition_frequencies_agree(case):
    # Both methods reduce the same symmetric-definite pencil to congruent
    # ones (D = N T, T non-singular), so the eigenvalues are identical in
    # exact arithmetic; round-off is ~cond(T) * eps ~ 1e-13 here.  The
    # required 1e-8 relative leaves ample margin.
    _, sus, asm = case
    fp = modal_analysis(sus, "partition", asm=asm, damped=False).frequencies
    fn = modal_analysis(sus, "nullspace", asm=asm, damped=False).frequencies
    assert len(fp) == len(fn) == 48 - asm.Phi_q.shape[0]
    assert np.all(fp > 0)
    assert_allclose(fp, fn, rtol=1e-8, atol=1e-8 * fn.max())


def test_mode_shapes_satisfy_constraints_and_are_mass_orthonormal(standing):
    sus, asm = standing
    Q = modal_analysis(sus, asm=asm, damped=False).shapes
    assert_allclose(asm.Phi_q @ Q, 0.0, atol=1e-10 * np.abs(Q).max())
    assert_allclose(Q.T @ asm.M @ Q, np.eye(Q.shape[1]), atol=1e-10)


# ------------------------------------------------ mirror symmetry
def test_mirror_operator_is_orthogonal_involution(standing):
    sus, _ = standing
    S = sus.mirror_operator()
    assert_allclose(S @ S, np.eye(48), atol=0)
    assert_allclose(S.T @ S, np.eye(48), atol=0)


def test_model_matrices_are_mirror_symmetric(case):
    # Right side = mirrored left side, so S X S = X for M, K, C and S maps
    # the constraint null space onto itself (Phi_q S N = 0).  Only round-off
    # of the mirrored geometry separates them: 1e-12 relative.
    _, sus, asm = case
    S = sus.mirror_operator()
    for name in ("M", "K", "C"):
        X = getattr(asm, name)
        assert_allclose(S @ X @ S, X, atol=1e-12 * np.abs(X).max(), err_msg=name)
    N = null_space_basis(asm.Phi_q, 48)
    assert_allclose(asm.Phi_q @ S @ N, 0.0, atol=1e-12 * np.abs(asm.Phi_q).max())


def test_modes_are_symmetric_or_antisymmetric(case):
    # A mirror-symmetric system with simple eigenvalues has every mode
    # either symmetric (S q = q) or antisymmetric (S q = -q); the labeller
    # must then call them in_phase / out_of_phase.
    _, sus, asm = case
    S = sus.mirror_operator()
    res = modal_analysis(sus, asm=asm, damped=False)
    n_sym = 0
    for mode in res.modes:
        q = mode.shape
        qs = 0.5 * (q + S @ q)
        share = (qs @ asm.M @ qs) / (q @ asm.M @ q)  # kinetic-energy share, 0 or 1
        if share > 0.5:
            n_sym += 1
            assert share == pytest.approx(1.0, abs=1e-9)
            assert mode.phase == "in_phase", mode
        else:
            assert share == pytest.approx(0.0, abs=1e-9)
            assert mode.phase == "out_of_phase", mode
    assert 0 < n_sym < len(res.modes)  # both families occur


# ------------------------------------------------ MAC
def test_mac_known_values():
    # MAC = cos^2 of the angle between the vectors.
    a = np.array([[1.0], [0.0]])
    b = np.column_stack([[1.0, 0.0], [1.0, 1.0], [0.0, 2.0], [1.0, math.sqrt(3.0)]])
    assert_allclose(mac(a, b), [[1.0, 0.5, 0.0, 0.25]], atol=1e-15)


def test_mac_of_orthonormal_set_is_identity():
    Q, _ = np.linalg.qr(np.random.default_rng(3).normal(size=(12, 5)))
    assert_allclose(mac(Q, Q), np.eye(5), atol=1e-14)


def test_mac_of_mode_set_with_itself(standing):
    sus, asm = standing
    res = modal_analysis(sus, asm=asm, damped=False)
    Q = res.shapes
    MM = mac(Q, Q)
    # Plain (unweighted) MAC: unit diagonal, symmetric, bounded by 1
    # (Cauchy-Schwarz).  The modes are M-orthogonal, not orthogonal, so the
    # off-diagonal terms are not zero in general ...
    assert_allclose(np.diag(MM), 1.0, rtol=1e-12)
    assert_allclose(MM, MM.T, atol=1e-14)
    assert MM.min() >= 0.0 and MM.max() <= 1.0 + 1e-12
    # ... except between a symmetric and an antisymmetric mode: S is
    # orthogonal, so q_s . q_a = (S q_s) . (S q_a) = -q_s . q_a = 0.
    sym = np.array([m.phase == "in_phase" for m in res.modes])
    assert_allclose(MM[np.ix_(sym, ~sym)], 0.0, atol=1e-12)
    # Mass-weighted shapes M^(1/2) q are orthonormal: their MAC is identity.
    W = sla.cholesky(asm.M, lower=False) @ Q
    assert_allclose(mac(W, W), np.eye(Q.shape[1]), atol=1e-10)


def test_mac_invariant_to_scaling_and_sign(standing):
    sus, asm = standing
    Q = modal_analysis(sus, asm=asm, damped=False).shapes
    rng = np.random.default_rng(5)
    k = Q.shape[1]
    a = rng.uniform(0.1, 10, k) * np.exp(1j * rng.uniform(0, 2 * np.pi, k))  # complex scale
    b = -rng.uniform(0.1, 10, k)  # negative real scale
    assert_allclose(mac(Q * a, Q * b), mac(Q, Q), rtol=1e-12, atol=1e-15)


# ------------------------------------------------ damped modes
def test_damped_modes_with_shipped_data(standing):
    sus, asm = standing
    res = modal_analysis(sus, asm=asm)
    z = np.array([m.damping_ratio for m in res.modes])
    fd = np.array([m.damped_frequency_hz for m in res.modes])
    f = res.frequencies
    # zeta = -Re(s)/|s| lies in [0, 1] by construction; zeta == 1 means the
    # mode is over-damped (real eigenvalues) and then has no damped frequency.
    assert np.all(z >= 0.0) and np.all(z <= 1.0)
    over = z >= 1.0 - 1e-12
    assert_allclose(fd[over], 0.0, atol=1e-9 * f.max())
    assert np.all(fd[~over] > 0)
    assert over.sum() < len(z) / 2  # most modes oscillate
    # Lightly damped modes: s = -zeta w +- i w sqrt(1 - zeta^2) holds exactly
    # for proportional damping; the non-proportional part only shifts |s| at
    # second order (coupling c_ij^2 / (w_i^2 - w_j^2)), well below 1 %.
    light = z < 0.2
    assert light.sum() >= 6
    assert_allclose(fd[light], f[light] * np.sqrt(1 - z[light] ** 2), rtol=1e-2)


def test_rayleigh_damping_closed_form(standing):
    # C = alpha M + beta K is diagonalized by the undamped modes, so each
    # mode has exactly zeta = alpha/(2 w) + beta w / 2 and damped frequency
    # w sqrt(1 - zeta^2).  Round-off of the 46x46 non-symmetric eigenproblem
    # is ~eps * |A| / |s| <= 1e-9 relative for the lowest mode.
    sus, asm = standing
    alpha, beta = 2.0, 2.0e-5  # [1/s], [s]: zeta between ~0.01 and ~0.1
    res = modal_analysis(sus, asm=with_damping(asm, alpha * asm.M + beta * asm.K))
    w = 2 * np.pi * res.frequencies
    zeta = alpha / (2 * w) + beta * w / 2
    assert zeta.max() < 0.5
    assert_allclose([m.damping_ratio for m in res.modes], zeta, rtol=1e-7)
    assert_allclose([m.damped_frequency_hz for m in res.modes],
                    res.frequencies * np.sqrt(1 - zeta**2), rtol=1e-7)


def test_uniform_single_dof_closed_form(standing):
    # Every coordinate an identical oscillator (M = m I, K = k I, C = c I):
    # whatever the constraints, all modes have w^2 = k/m and
    # zeta = c / (2 sqrt(k m)) -- the single-DOF closed form.
    sus, asm = standing
    m, k, c = 3.0, 4.0e4, 70.0
    I = np.eye(48)
    res = modal_analysis(sus, asm=Assembly(m * I, c * I, k * I, asm.Phi_q, asm.joint_rows))
    assert_allclose(res.frequencies, math.sqrt(k / m) / (2 * math.pi), rtol=1e-10)
    zeta = c / (2 * math.sqrt(k * m))
    assert_allclose([md.damping_ratio for md in res.modes], zeta, rtol=1e-9)
    assert_allclose([md.damped_frequency_hz for md in res.modes],
                    math.sqrt(k / m) * math.sqrt(1 - zeta**2) / (2 * math.pi), rtol=1e-9)


@pytest.mark.parametrize("eps", [1e-2, 1e-3])
def test_light_damping_first_order_perturbation(standing, eps):
    # Scaling the shipped damping by eps: zeta_i = eps psi_i^T C_D psi_i /
    # (2 w_i) + O(eps^2) (psi mass-normalized) and the damped natural
    # frequency |s_i| = w_i (1 + O(eps^2)).  Both errors are bounded by eps^2
    # (the O(1) constants are the squared modal coupling terms, < 1 here).
    sus, asm = standing
    a = with_damping(asm, eps * asm.C)
    res = modal_analysis(sus, asm=a)
    MD, CD, KD, _ = reduce(a)
    w2, Psi = sla.eigh(KD, MD)
    w = np.sqrt(w2)
    zeta1 = np.einsum("ij,ij->j", Psi, CD @ Psi) / (2 * w)
    z = np.array([m.damping_ratio for m in res.modes])
    fd = np.array([m.damped_frequency_hz for m in res.modes])
    assert_allclose(z, zeta1, rtol=eps**2)
    assert_allclose(fd, res.frequencies * np.sqrt(1 - z**2), rtol=eps**2)
