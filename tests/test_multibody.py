"""Tests of the generic linear multibody core against independent truth.

Every expected value here is computed by hand from statics or dynamics
(force and moment balance, parallel-axis theorem, the string under tension,
finite differences of the exact nonlinear constraint and force functions),
never by re-running the code under test.

Tolerances: the linear systems involved are small (6 to 12 unknowns) and well
conditioned (condition numbers below about 1e4 by construction), so closed
forms are met to ~1e-12 relative; we use 1e-9 relative for them.  Finite
differences are central with step h = 1e-6 (m or rad) on functions whose
third derivatives are O(1) in the chosen units: truncation error ~h^2 = 1e-12
and round-off ~eps * |f| / h ~ 1e-10 * |f|, so 1e-7 relative to the largest
entry is a safe bound that still catches any missing term (those are O(1)
relative).
"""

import numpy as np
import pytest
import scipy.linalg as sla
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from fmus.suspension.modal import partition, reduce
from fmus.suspension.multibody import (
    AxialSpring,
    Body,
    Bushing,
    ContactSpring,
    Cylindrical,
    Fixed,
    Model,
    MultibodyError,
    PointLoad,
    PointOnLine,
    Revolute,
    Spherical,
    Translational,
    Universal,
    null_space_basis,
    skew,
)

RTOL = 1e-9  # closed forms (see module docstring)
FD_STEP = 1e-6
FD_RTOL = 1e-7  # finite differences, relative to the largest entry


def rot(v):
    return Rotation.from_rotvec(v).as_matrix()


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def rigid_motion_about(point, w, cm):
    """6-vector of a body (cm ``cm``) rotating by ``w`` about ``point``."""
    return np.concatenate([np.cross(w, cm - point), w])


def translation(t):
    return np.concatenate([t, np.zeros(3)])


def fd_jacobian(fun, cfg, n, h=FD_STEP):
    """Central difference of ``fun(cfg.update(dq, exact=True))`` in dq."""
    f0 = fun(cfg)
    J = np.zeros((len(f0), n))
    for k in range(n):
        e = np.zeros(n)
        e[k] = h
        J[:, k] = (fun(cfg.update(e, exact=True)) - fun(cfg.update(-e, exact=True))) / (2 * h)
    return J


def sym(A):
    return 0.5 * (A + A.T)


def gen_eigvals(K, M):
    return sla.eigh(K, M, eigvals_only=True)


# ------------------------------------------------ single body on a bushing
C_BODY = np.array([0.3, -0.2, 0.5])
P_BUSH = np.array([0.1, 0.25, 0.4])
E_BUSH = rot([0.4, -0.7, 0.2])
K_T = np.array([1.0e5, 2.0e5, 5.0e4])
K_R = np.array([800.0, 1500.0, 600.0])
MASS = 5.0
J_PRINCIPAL = np.array([0.12, 0.20, 0.31])


def body_on_bushing(cm=C_BODY, point=P_BUSH, frame=E_BUSH, inertia=None, damping=None):
    mdl = Model()
    J = rot([0.1, 0.2, -0.3]) @ np.diag(J_PRINCIPAL) @ rot([0.1, 0.2, -0.3]).T \
        if inertia is None else inertia
    mdl.add_body(Body("block", MASS, J, cm))
    mdl.add_element(Bushing("mount", mdl.marker(None, point), mdl.marker("block", point),
                            np.concatenate([K_T, K_R]), damping=damping, frame=frame))
    return mdl.finalize()


def test_single_body_bushing_static_deflection_matches_force_balance():
    # Load: force F at point A and a moment Mo, both in global axes.
    mdl = body_on_bushing()
    A = np.array([0.5, 0.1, 0.3])
    F = np.array([120.0, -80.0, 200.0])
    Mo = np.array([5.0, -3.0, 7.0])
    f = PointLoad(mdl.marker("block", A), F, Mo).generalized(mdl, mdl.ref)

    # Hand solution.  The bushing acts at P with force -Kt u (u: displacement
    # of P) and moment -Kr theta, Kt = E diag(k_t) E^T, Kr = E diag(k_r) E^T.
    # Force balance: F = Kt u.  Moment balance about P: (A-P) x F + Mo = Kr theta.
    Kt = E_BUSH @ np.diag(K_T) @ E_BUSH.T
    Kr = E_BUSH @ np.diag(K_R) @ E_BUSH.T
    u = np.linalg.solve(Kt, F)
    theta = np.linalg.solve(Kr, np.cross(A - P_BUSH, F) + Mo)
    dr = u + np.cross(theta, C_BODY - P_BUSH)  # cm moves as the rigid body

    dq, lam = mdl.solve_static(f)
    assert lam.shape == (0,)
    assert_allclose(dq[:3], dr, rtol=RTOL, atol=0)
    assert_allclose(dq[3:], theta, rtol=RTOL, atol=0)


def test_single_body_bushing_stiffness_is_congruence_transform():
    # K = T^T blockdiag(Kt, Kr) T with T = [[I, -skew(P - c)], [0, I]]: the
    # bushing point moves by dr + theta x (P - c).
    mdl = body_on_bushing()
    T = np.block([[np.eye(3), -skew(P_BUSH - C_BODY)], [np.zeros((3, 3)), np.eye(3)]])
    Kb = sla.block_diag(E_BUSH @ np.diag(K_T) @ E_BUSH.T, E_BUSH @ np.diag(K_R) @ E_BUSH.T)
    asm = mdl.assemble()
    scale = np.abs(asm.K).max()
    assert_allclose(asm.K, T.T @ Kb @ T, rtol=0, atol=RTOL * scale)
    assert_allclose(asm.M[:3, :3], MASS * np.eye(3), rtol=RTOL)


def test_single_body_bushing_damping_proportional_to_stiffness():
    # Local damping 0.01 s * local stiffness -> global C = 0.01 s * K exactly.
    mdl = body_on_bushing(damping=0.01 * np.concatenate([K_T, K_R]))
    asm = mdl.assemble()
    assert_allclose(asm.C, 0.01 * asm.K, rtol=0, atol=RTOL * np.abs(asm.K).max())


@pytest.mark.parametrize("frame", [np.eye(3), E_BUSH], ids=["global_axes", "rotated_axes"])
def test_single_body_bushing_natural_frequencies_diagonal(frame):
    # Bushing at the cm, principal axes of inertia = bushing axes: six
    # uncoupled oscillators, w^2 = k/m and k_rot/J (independent of how the
    # common frame is oriented).
    mdl = body_on_bushing(cm=P_BUSH, point=P_BUSH, frame=frame,
                          inertia=frame @ np.diag(J_PRINCIPAL) @ frame.T)
    asm = mdl.assemble()
    expected = np.sort(np.concatenate([K_T / MASS, K_R / J_PRINCIPAL]))
    assert_allclose(gen_eigvals(asm.K, asm.M), expected, rtol=RTOL)


# ------------------------------------------------ pendulum on a revolute joint
Q_PEND = rot([0.3, -0.5, 0.8])  # the whole pendulum is turned by Q (generic axes)
L_CM, L_TIP = 0.35, 0.6  # pivot -> cm, pivot -> tip along -z_local [m]
M_PEND = 2.5
J_CM = np.array([0.04, 0.05, 0.01])  # principal moments at the cm, local axes
K_TORS = 300.0  # bushing rotational rate about the hinge (local y) [N m/rad]
K_TIP = 2.0e3  # tip spring along local x [N/m]


def pendulum(k_tors=K_TORS, k_tip=K_TIP):
    """Rod hanging from a hinge at the origin, hinge axis Q y; torsional
    spring at the hinge and a translational spring at the tip along Q x."""
    ax, ay, az = Q_PEND.T
    mdl = Model()
    cm, tip = -L_CM * az, -L_TIP * az
    mdl.add_body(Body("rod", M_PEND, Q_PEND @ np.diag(J_CM) @ Q_PEND.T, cm))
    pivot = np.zeros(3)
    mdl.add_joint(Revolute("hinge", mdl.marker("rod", pivot), mdl.marker(None, pivot), ay))
    if k_tors:
        mdl.add_element(Bushing("torsion", mdl.marker(None, pivot), mdl.marker("rod", pivot),
                                [1e6, 1e6, 1e6, 5e4, k_tors, 5e4], frame=Q_PEND))
    if k_tip:
        mdl.add_element(AxialSpring("tip_spring", mdl.marker("rod", tip),
                                    mdl.marker(None, tip + 0.3 * ax), k_tip))
    return mdl.finalize(), cm, tip


@pytest.mark.parametrize("k_tors, k_tip", [(K_TORS, 0.0), (0.0, K_TIP), (K_TORS, K_TIP)],
                         ids=["torsion", "tip_spring", "both"])
@pytest.mark.parametrize("method", ["nullspace", "partition"])
def test_pendulum_frequency_parallel_axis(k_tors, k_tip, method):
    # J_pivot = J_cm,yy + m l^2 (parallel axis); k_eff = k_tors + k_tip L_tip^2
    # (the tip moves along the spring by L_tip * theta).
    mdl, _, _ = pendulum(k_tors, k_tip)
    MD, _, KD, D = reduce(mdl.assemble(), method)
    assert D.shape == (6, 1)
    w2 = gen_eigvals(KD, MD)
    J_pivot = J_CM[1] + M_PEND * L_CM**2
    assert_allclose(w2, [(k_tors + k_tip * L_TIP**2) / J_pivot], rtol=RTOL)


def test_pendulum_lagrange_multipliers_are_hinge_reaction():
    mdl, cm, tip = pendulum()
    ax, ay, az = Q_PEND.T
    F = Q_PEND @ np.array([40.0, -25.0, 60.0])  # at the tip, global axes
    f = PointLoad(mdl.marker("rod", tip), F).generalized(mdl, mdl.ref)
    dq, lam = mdl.solve_static(f)

    # Hand solution: rotation theta about the hinge from the moment balance
    # about the axis; the bushing at the (fixed) pivot only gives -k_tors theta.
    k_eff = K_TORS + K_TIP * L_TIP**2
    theta = np.cross(tip, F) @ ay / k_eff
    u_tip = theta * np.cross(ay, tip)
    f_spring = -K_TIP * (u_tip @ ax) * ax  # tip spring along ax
    R = -(F + f_spring)  # hinge reaction force on the rod (force balance)
    # Reaction moment about the pivot (moment balance; perpendicular to the axis).
    M_c = -(np.cross(tip, F + f_spring) - K_TORS * theta * ay)
    assert abs(M_c @ ay) < RTOL * np.linalg.norm(M_c)

    assert_allclose(dq[3:], theta * ay, rtol=0, atol=RTOL * abs(theta))
    # Joint rows are (p_rod - p_ground) . e_k first: lambda = -R.
    rows = mdl.assemble().joint_rows["hinge"]
    assert_allclose(lam[rows][:3], -R, rtol=RTOL)
    # The whole constraint wrench on the rod, -Phi_q^T lambda, at the cm.
    Phi_q = mdl.assemble().Phi_q
    wrench = -Phi_q.T @ lam
    assert_allclose(wrench[:3], R, rtol=RTOL)
    assert_allclose(wrench[3:], M_c + np.cross(0 - cm, R), rtol=RTOL)


# ------------------------------------------------ joints
P_J = np.array([0.5, -0.2, 0.1])
A_J = unit([0.3, 0.8, -0.5])
B_J = unit(np.cross(A_J, [1.0, 0.0, 0.0]))  # perpendicular to A_J
CM1 = np.array([0.2, 0.1, -0.3])
CM2 = np.array([0.9, -0.4, 0.3])


def make_joint(kind, mi, mj, on_line):
    """Joint of ``kind``; ``on_line`` is a second marker displaced along the
    axis (line joints need not have coincident points)."""
    if kind == "spherical":
        return Spherical("j", mi, mj)
    if kind == "universal":
        return Universal("j", mi, mj, A_J, B_J)
    if kind == "revolute":
        return Revolute("j", mi, mj, A_J)
    if kind == "cylindrical":
        return Cylindrical("j", mi, on_line, A_J)
    if kind == "translational":
        return Translational("j", mi, on_line, A_J)
    if kind == "point_on_line":
        return PointOnLine("j", mi, on_line, A_J)
    if kind == "fixed":
        return Fixed("j", mi, mj)
    raise AssertionError(kind)


def rot_p(w):
    return rigid_motion_about(P_J, np.asarray(w, float), CM1)


# Free motions of body 1 relative to ground, and the DOF each joint removes.
JOINTS = {
    "spherical": (3, [rot_p(e) for e in np.eye(3)]),
    "universal": (4, [rot_p(A_J), rot_p(B_J)]),
    "revolute": (5, [rot_p(A_J)]),
    "cylindrical": (4, [rot_p(A_J), translation(A_J)]),
    "translational": (5, [translation(A_J)]),
    "point_on_line": (2, [rot_p(e) for e in np.eye(3)] + [translation(A_J)]),
    "fixed": (6, []),
}


def joint_to_ground(kind):
    mdl = Model()
    mdl.add_body(Body("b1", 1.0, np.eye(3), CM1))
    j = make_joint(kind, mdl.marker("b1", P_J), mdl.marker(None, P_J),
                   mdl.marker(None, P_J + 0.15 * A_J))
    mdl.add_joint(j)
    return mdl.finalize()


def joint_between_bodies(kind):
    mdl = Model()
    mdl.add_body(Body("b1", 1.0, np.eye(3), CM1))
    mdl.add_body(Body("b2", 2.0, 2 * np.eye(3), CM2))
    j = make_joint(kind, mdl.marker("b1", P_J), mdl.marker("b2", P_J),
                   mdl.marker("b2", P_J + 0.15 * A_J))
    mdl.add_joint(j)
    return mdl.finalize()


@pytest.mark.parametrize("kind", list(JOINTS))
def test_joint_removes_dof_and_allows_free_motions(kind):
    removed, free = JOINTS[kind]
    mdl = joint_to_ground(kind)
    Phi_q = mdl.assemble().Phi_q
    assert Phi_q.shape == (removed, 6)
    assert np.linalg.matrix_rank(Phi_q, tol=1e-10) == removed
    if free:
        V = np.column_stack(free)
        # Phi_q entries are O(1); the free motions must be exactly in the null space.
        assert_allclose(Phi_q @ V, 0.0, atol=1e-12)
        # ... and span all of it (dimension 6 - removed).
        assert np.linalg.matrix_rank(V, tol=1e-10) == 6 - removed
    assert null_space_basis(Phi_q, 6).shape[1] == 6 - removed


@pytest.mark.parametrize("kind", list(JOINTS))
def test_joint_between_bodies_rank_and_common_rigid_motion(kind):
    removed, free = JOINTS[kind]
    mdl = joint_between_bodies(kind)
    Phi_q = mdl.assemble().Phi_q
    assert np.linalg.matrix_rank(Phi_q, tol=1e-10) == removed == Phi_q.shape[0]
    # Both bodies moving as one rigid body (about the origin) violate nothing.
    for t, w in [(e, np.zeros(3)) for e in np.eye(3)] + [(np.zeros(3), e) for e in np.eye(3)]:
        q = np.concatenate([t + np.cross(w, CM1), w, t + np.cross(w, CM2), w])
        assert_allclose(Phi_q @ q, 0.0, atol=1e-12)
    # Body 1 doing a free relative motion with body 2 at rest is allowed too.
    for v in free:
        assert_allclose(Phi_q @ np.concatenate([v, np.zeros(6)]), 0.0, atol=1e-12)


@pytest.mark.parametrize("pair", ["bodies", "ground"])
@pytest.mark.parametrize("kind", list(JOINTS))
def test_constraint_jacobian_matches_finite_difference(kind, pair):
    mdl = joint_between_bodies(kind) if pair == "bodies" else joint_to_ground(kind)
    rng = np.random.default_rng(1)
    dq0 = rng.uniform(-1, 1, mdl.n) * np.tile([0.03, 0.03, 0.03, 0.3, 0.3, 0.3],
                                              len(mdl.bodies))
    cfg = mdl.ref.update(dq0, exact=True)  # rotated, displaced, not assembled
    _, J, _ = mdl.constraints(cfg)
    J_fd = fd_jacobian(lambda c: mdl.constraints(c)[0], cfg, mdl.n)
    assert_allclose(J, J_fd, rtol=0, atol=FD_RTOL * np.abs(J).max())


# ------------------------------------------------ elements: tangent stiffness
def two_bodies():
    mdl = Model()
    mdl.add_body(Body("a", 2.0, rot([0.2, 0.1, 0]) @ np.diag([0.1, 0.2, 0.3]) @ rot([0.2, 0.1, 0]).T,
                      [0.1, 0.2, 0.3]))
    mdl.add_body(Body("b", 3.0, np.diag([0.2, 0.25, 0.3]), [0.5, -0.2, 0.1]))
    return mdl


def element_case(name):
    """Model with one element of the named kind, markers away from the cm."""
    mdl = two_bodies()
    mk = mdl.marker
    kv = [1e4, 2e4, 3e4, 100.0, 200.0, 300.0]
    if name == "bushing_coincident":
        el = Bushing("e", mk("a", [0.3, 0.0, 0.2]), mk("b", [0.3, 0.0, 0.2]), kv,
                     frame=rot([0.3, -0.2, 0.5]))
    elif name == "bushing_offset":  # markers not coincident (d0 != 0)
        el = Bushing("e", mk("a", [0.2, 0.1, 0.0]), mk("b", [0.4, 0.0, 0.2]), kv,
                     frame=rot([0.3, -0.2, 0.5]))
    elif name == "bushing_ground":
        el = Bushing("e", mk(None, [0.2, 0.1, 0.0]), mk("b", [0.2, 0.1, 0.0]), kv,
                     frame=rot([-0.6, 0.1, 0.2]))
    elif name == "axial_tension":
        el = AxialSpring("e", mk("a", [0.0, 0.3, 0.4]), mk("b", [0.6, -0.1, 0.0]), 5e4,
                         preload=800.0)
    elif name == "axial_compression_ground":
        el = AxialSpring("e", mk(None, [0.2, 0.4, 0.9]), mk("b", [0.6, -0.1, 0.0]), 5e4,
                         preload=-5600.0)
    elif name == "contact_preloaded":
        el = ContactSpring("e", mk("b", [0.55, -0.25, -0.2]), [1e5, 8e4, 2e5],
                           preload=[100.0, -50.0, 4000.0])
    else:
        raise AssertionError(name)
    mdl.add_element(el)
    return mdl.finalize(), el


ELEMENTS = ["bushing_coincident", "bushing_offset", "bushing_ground", "axial_tension",
            "axial_compression_ground", "contact_preloaded"]


def check_tangent(mdl, el, cfg):
    K, _ = el.stiffness_damping(mdl, cfg)
    K_fd = -fd_jacobian(lambda c: el.force(mdl, c), cfg, mdl.n)
    # Rotation-vector increments do not commute: with a loaded element the
    # force derivative has a skew part (half the transmitted moment); the
    # symmetric part is the energy Hessian the tangent must equal.
    assert_allclose(sym(K), sym(K_fd), rtol=0, atol=FD_RTOL * np.abs(K).max())


@pytest.mark.parametrize("name", ELEMENTS)
def test_element_tangent_matches_finite_difference_at_reference(name):
    mdl, el = element_case(name)
    check_tangent(mdl, el, mdl.ref)


@pytest.mark.parametrize("name", ["axial_tension", "axial_compression_ground",
                                  "contact_preloaded"])
def test_element_tangent_matches_finite_difference_when_deformed(name):
    # Springs' tangents are exact at any configuration (their energy is a
    # function of the marker positions only).
    mdl, el = element_case(name)
    rng = np.random.default_rng(7)
    dq0 = rng.uniform(-1, 1, mdl.n) * np.tile([0.02, 0.02, 0.02, 0.2, 0.2, 0.2], 2)
    check_tangent(mdl, el, mdl.ref.update(dq0, exact=True))


def test_element_zero_force_at_reference_without_preload():
    for name in ("bushing_coincident", "bushing_offset", "bushing_ground"):
        mdl, el = element_case(name)
        assert_allclose(el.force(mdl, mdl.ref), 0.0, atol=1e-9)


# ------------------------------------------------ preload geometric stiffness
N_SPRING = unit([0.2, -0.5, 0.8])
L_SPRING = 0.4
K_AX = 3.0e4
M_BEAD = 1.5


def bead(tension, both_sides=False):
    """Body attached at its cm to ground by a preloaded spring along n (and
    optionally a second one on the opposite side: a bead on a string)."""
    mdl = Model()
    mdl.add_body(Body("bead", M_BEAD, 1e-3 * np.eye(3), np.zeros(3)))
    mdl.add_element(AxialSpring("s1", mdl.marker(None, -L_SPRING * N_SPRING),
                                mdl.marker("bead", np.zeros(3)), K_AX, preload=tension))
    if both_sides:
        mdl.add_element(AxialSpring("s2", mdl.marker("bead", np.zeros(3)),
                                    mdl.marker(None, L_SPRING * N_SPRING), K_AX,
                                    preload=tension))
    return mdl.finalize()


@pytest.mark.parametrize("tension", [300.0, -300.0], ids=["tension", "compression"])
def test_axial_spring_geometric_stiffness_closed_form(tension):
    # Translational stiffness k n n^T + T/L (I - n n^T); no rotational
    # stiffness (attached at the cm).  Compression gives negative lateral
    # stiffness (the buckling tendency of a compressed spring).
    asm = bead(tension).assemble()
    P = np.eye(3) - np.outer(N_SPRING, N_SPRING)
    expected = K_AX * np.outer(N_SPRING, N_SPRING) + tension / L_SPRING * P
    assert_allclose(asm.K[:3, :3], expected, rtol=0, atol=RTOL * K_AX)
    assert_allclose(asm.K[3:, :], 0.0, atol=RTOL * K_AX)


def test_tensioned_spring_lateral_frequency():
    # w_lat = sqrt((T/L)/m) twice, w_axial = sqrt(k/m); rotations are free.
    T = 300.0
    asm = bead(T).assemble()
    w2 = gen_eigvals(asm.K[:3, :3], asm.M[:3, :3])
    assert_allclose(w2, np.sort([T / L_SPRING / M_BEAD] * 2 + [K_AX / M_BEAD]), rtol=RTOL)


def test_bead_on_string_lateral_frequency():
    # Classic bead at the middle of a string of tension T and half-length L:
    # w^2 = 2 T / (m L) laterally, 2 k / m along the string.
    T = 450.0
    asm = bead(T, both_sides=True).assemble()
    w2 = gen_eigvals(asm.K[:3, :3], asm.M[:3, :3])
    assert_allclose(w2, np.sort([2 * T / L_SPRING / M_BEAD] * 2 + [2 * K_AX / M_BEAD]),
                    rtol=RTOL)


def string_pendulum(a_cm):
    """Rod hinged at the origin about y, tip at depth l pulled down by a
    spring of tension T and length L (like a pendulum in gravity T)."""
    l, L, T = 0.8, 0.5, 200.0
    mdl = Model()
    mdl.add_body(Body("rod", 2.0, np.diag([0.1, 0.1, 0.01]), [0.0, 0.0, -a_cm]))
    mdl.add_joint(Revolute("hinge", mdl.marker("rod", np.zeros(3)),
                           mdl.marker(None, np.zeros(3)), [0, 1, 0]))
    mdl.add_element(AxialSpring("string", mdl.marker("rod", [0, 0, -l]),
                                mdl.marker(None, [0, 0, -l - L]), 1e3, preload=T))
    mdl.finalize()
    # Moment about the hinge after a rotation theta: the tip is displaced
    # l theta sideways, so the tension's arm is l theta (moment T l theta) and
    # the string turns by l theta / L (lateral force T l theta / L, arm l).
    k_theta = T * l * (1 + l / L)
    return mdl, k_theta, 0.1 + 2.0 * a_cm**2


def test_string_pendulum_preload_stiffness_cm_at_hinge():
    mdl, k_theta, J_pivot = string_pendulum(0.0)
    MD, _, KD, _ = reduce(mdl.assemble(), "nullspace")
    assert_allclose(gen_eigvals(KD, MD), [k_theta / J_pivot], rtol=RTOL)


def test_string_pendulum_preload_stiffness_cm_below_hinge():
    # The hinge carries the string's tension T at a distance a = 0.4 m from
    # the cm: its reaction stiffness T a = 80 N m/rad closes the gap between
    # the element tangent (336 N m/rad) and the closed form k_theta = 416.
    # Multipliers in closed form: the hinge holds the rod up with
    # lambda_pt = Q^e = (0, 0, -T), its two alignment rows carry nothing.
    mdl, k_theta, J_pivot = string_pendulum(0.4)
    lam = np.array([0.0, 0.0, -200.0, 0.0, 0.0])
    assert_allclose(mdl.multipliers(mdl.ref)[0], lam, atol=1e-9)
    MD, _, KD, _ = reduce(mdl.assemble(lam=lam), "nullspace")
    assert_allclose(gen_eigvals(KD, MD), [k_theta / J_pivot], rtol=RTOL)
    # Without the multipliers the loaded hinge's stiffness is missing.
    MD, _, KD, _ = reduce(mdl.assemble(), "nullspace")
    assert gen_eigvals(KD, MD)[0] < 0.85 * k_theta / J_pivot


def _joint_case(kind, ground):
    mdl = Model()
    mdl.add_body(Body("a", 1.0, np.eye(3), [0.1, 0.2, -0.3]))
    if not ground:
        mdl.add_body(Body("b", 1.0, np.eye(3), [-0.2, 0.1, 0.4]))
    P = np.array([0.05, -0.1, 0.2])
    mi, mj = mdl.marker("a", P), mdl.marker(None if ground else "b", P)
    ax = unit([0.3, 0.5, 0.8])
    if kind is Universal:
        joint = Universal("j", mi, mj, unit(np.cross(ax, [1.0, 0, 0])), ax)
    elif kind in (Spherical, Fixed):
        joint = kind("j", mi, mj)
    else:
        joint = kind("j", mi, mj, ax)
    mdl.add_joint(joint)
    return mdl.finalize(), joint


@pytest.mark.parametrize("ground", [False, True], ids=["two_bodies", "to_ground"])
@pytest.mark.parametrize("kind", [Spherical, Universal, Revolute, Cylindrical, Translational,
                                  PointOnLine, Fixed], ids=lambda k: k.__name__)
def test_joint_reaction_stiffness_against_finite_differences(kind, ground):
    # Independent truth: central differences of the reaction Phi_q(q)^T lam
    # under the exact (finite-rotation) update.  Its symmetric part is the
    # Hessian of lam . Phi in exponential coordinates; the skew rest is half
    # the reaction moment.  Random pose and multipliers O(100), FD error
    # ~h^2 * 100 + eps * 100 / h ~ 1e-8 against entries O(10-100).
    rng = np.random.default_rng(7)
    mdl, joint = _joint_case(kind, ground)
    cfg = mdl.ref.update(0.2 * rng.normal(size=mdl.n), exact=True)
    lam = 100.0 * rng.normal(size=len(joint.rows))
    H = mdl.joint_stiffness(cfg, lam)
    F = np.zeros((mdl.n, mdl.n))
    for c in range(mdl.n):
        dq = np.zeros(mdl.n)
        dq[c] = FD_STEP
        fp = mdl.constraints(cfg.update(dq))[1].T @ lam
        fm = mdl.constraints(cfg.update(-dq))[1].T @ lam
        F[:, c] = (fp - fm) / (2 * FD_STEP)
    assert_allclose(H, H.T, atol=0)
    assert_allclose(H, 0.5 * (F + F.T), atol=FD_RTOL * np.abs(H).max())
    assert np.abs(H).max() > 1.0  # a loaded joint does have this stiffness


def test_joint_stiffness_rejects_wrong_multiplier_count():
    mdl, _ = _joint_case(Spherical, True)
    with pytest.raises(MultibodyError, match="multipliers"):
        mdl.assemble(lam=np.zeros(2))


# ------------------------------------------------ bad data
@pytest.mark.parametrize("mass", [0.0, -1.0, float("nan")])
def test_bad_mass_names_body(mass):
    with pytest.raises(MultibodyError, match=r"'knuckle_left'.*mass"):
        Body("knuckle_left", mass, np.eye(3), np.zeros(3))


@pytest.mark.parametrize("inertia", [np.diag([1.0, 1.0, -0.1]), np.diag([1.0, 0.0, 1.0]),
                                     np.array([[1.0, 2.0, 0], [2.0, 1.0, 0], [0, 0, 1.0]])],
                         ids=["negative", "zero", "indefinite"])
def test_inertia_not_positive_definite_names_body(inertia):
    with pytest.raises(MultibodyError, match=r"'hub'.*positive definite"):
        Body("hub", 1.0, inertia, np.zeros(3))


def test_good_body_is_accepted():
    Body("hub", 1.0, np.diag([1.0, 2.0, 3.0]), np.zeros(3))


def test_negative_stiffness_names_element():
    mdl = two_bodies()
    mi, mj = mdl.marker("a", [0, 0, 0]), mdl.marker("b", [0, 0, 0])
    with pytest.raises(MultibodyError, match="'bush_A_left'"):
        Bushing("bush_A_left", mi, mj, [1e4, 1e4, -1e4, 1, 1, 1])
    with pytest.raises(MultibodyError, match="'strut_spring'"):
        AxialSpring("strut_spring", mi, mj, -2e4)
    with pytest.raises(MultibodyError, match="'tire_contact'"):
        ContactSpring("tire_contact", mj, [1e5, -1e5, 2e5])


def test_spherical_points_not_coinciding_names_joint():
    mdl = two_bodies()
    mdl.add_joint(Spherical("ball_joint_left", mdl.marker("a", [0.3, 0, 0]),
                            mdl.marker("b", [0.3, 0, 0.01])))
    with pytest.raises(MultibodyError, match=r"'ball_joint_left'.*coincide"):
        mdl.finalize()


def test_redundant_joints_singular_jacobian_names_body():
    mdl = Model()
    mdl.add_body(Body("door", 10.0, np.eye(3), [0.5, 0, 0]))
    for name, z in (("upper_hinge", 0.5), ("lower_hinge", -0.5)):
        p = [0.0, 0.0, z]
        mdl.add_joint(Revolute(name, mdl.marker("door", p), mdl.marker(None, p), [0, 0, 1]))
    mdl.finalize()
    with pytest.raises(MultibodyError, match=r"singular.*door"):
        mdl.check_topology()
    with pytest.raises(MultibodyError, match="redundant"):
        partition(mdl.assemble().Phi_q)


def test_unconstrained_body_is_named():
    # "arm" sits on a bushing; "link" hangs on it by a ball joint only and
    # can spin freely about it.
    mdl = Model()
    mdl.add_body(Body("arm", 3.0, np.diag([0.1, 0.2, 0.3]), [0, 0, 0]))
    mdl.add_body(Body("link", 1.0, np.diag([0.01, 0.02, 0.03]), [0.4, 0, 0]))
    mdl.add_element(Bushing("mount", mdl.marker(None, [0, 0, 0]), mdl.marker("arm", [0, 0, 0]),
                            [1e5] * 3 + [1e3] * 3))
    mdl.add_joint(Spherical("ball", mdl.marker("arm", [0.2, 0, 0]),
                            mdl.marker("link", [0.2, 0, 0])))
    mdl.finalize()
    with pytest.raises(MultibodyError, match="unconstrained") as exc:
        mdl.check_topology()
    assert "link" in str(exc.value) and "arm" not in str(exc.value)
    # Supporting the link removes the mechanism.
    mdl.elements.append(Bushing("link_mount", mdl.marker(None, [0.6, 0, 0]),
                                mdl.marker("link", [0.6, 0, 0]), [1e5] * 3 + [1e3] * 3))
    mdl.finalize()
    mdl.check_topology()


def test_well_posed_models_pass_topology_check():
    body_on_bushing().check_topology()
    pendulum()[0].check_topology()


@pytest.mark.parametrize("scale", [1e-9, 1e-4, 1e-2, 0.3, 1.5, 3.0])
def test_closed_form_rotation_maps_match_scipy(scale):
    """The closed-form log/exp maps used in the exact solver equal scipy's
    Rotation to 1e-12 (relative for the rotation vector)."""
    from scipy.spatial.transform import Rotation

    from fmus.suspension.multibody import _expm_rot, _rotvec
    rng = np.random.default_rng(1)
    for _ in range(100):
        v = rng.normal(size=3)
        v *= scale * rng.uniform(0.5, 1.0) / np.linalg.norm(v)
        R = Rotation.from_rotvec(v).as_matrix()
        np.testing.assert_allclose(_expm_rot(v), R, rtol=0, atol=1e-13)
        np.testing.assert_allclose(_rotvec(R), v, rtol=1e-11, atol=1e-20)
