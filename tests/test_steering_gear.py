"""The steering gear below the torsion bar (fmus/suspension/steering_gear.py)
against independent truth: its equations checked row by row on a small
hand-built Eq. 13 model, its parameter validation, and the physics of the
cut: the gear on the Eq. 13 model plus the upper column of the Steering
(closed through column_angle, column_rate, column_torque) is the same
system as the Eq. 13 model plus the whole column driven by the rack
(closed through rack_y, rack_vy, F_rack)."""

import math

import numpy as np
import pytest
from fmu_helpers import shipped_gear, shipped_steering
from scipy.optimize import linear_sum_assignment

from fmus.steering import steering as st
from fmus.suspension.mcpherson import build_suspension
from fmus.suspension.statespace import StateSpaceModel, state_space_matrices
from fmus.suspension.steering_gear import (
    GEAR_INPUTS,
    GEAR_OUTPUTS,
    GearParameterError,
    GearParameters,
    gear_ratio,
    with_steering_gear,
)

#: Gear fields shared with the whole-column reference (SteeringParameters).
GEAR_KEYS = ("column_inertia", "intermediate_shaft", "c_factor", "column_damping",
             "rack_damping", "rack_behind_axle")

#: EPS on, driver hands on, rack ahead of the axle, more column damping:
#: every term of both halves is exercised.
VARIANT = dict(eps_gain=2.0, hand_stiffness=20.0, hand_damping=0.5, hand_inertia=0.02,
               column_damping=0.5, rack_behind_axle=False, intermediate_shaft=1500.0,
               column_inertia=0.015, c_factor=0.05, rack_damping=7000.0, torsion_bar=120.0,
               wheel_inertia=0.04, wheel_damping=0.1)


def _gear_of(p):
    """GearParameters with the gear fields of SteeringParameters ``p``."""
    return GearParameters(**{k: getattr(p, k) for k in GEAR_KEYS})


# ------------------------------------------------------------ parameters
def test_gear_ratio_is_the_whole_column_reference():
    """The signed gear ratio is the whole-column reference's, and its
    closed form sigma 2 pi / c."""
    for behind in (True, False):
        g = gear_ratio(shipped_gear(rack_behind_axle=behind, c_factor=0.05))
        assert g == st.gear_ratio(shipped_steering(rack_behind_axle=behind, c_factor=0.05))
        # theta_p = g y; rack behind the axle: a left turn moves it to -y.
        assert g == pytest.approx((-1.0 if behind else 1.0) * 2 * math.pi / 0.05, rel=1e-15)


@pytest.mark.parametrize("name", ["column_inertia", "intermediate_shaft", "c_factor"])
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_positive_fields_reject_zero_and_negative(name, value):
    with pytest.raises(GearParameterError,
                       match=rf"steering-gear parameter {name} = {value!r} is out of range: "
                             r"allowed \(0, inf\)"):
        shipped_gear(**{name: value})


@pytest.mark.parametrize("name", ["column_damping", "rack_damping"])
def test_damping_fields_allow_zero_reject_negative(name):
    assert getattr(shipped_gear(**{name: 0.0}), name) == 0.0
    with pytest.raises(GearParameterError,
                       match=rf"steering-gear parameter {name} = -0.5 is out of range: "
                             r"allowed \[0, inf\)"):
        shipped_gear(**{name: -0.5})


@pytest.mark.parametrize("value", [float("nan"), float("inf"), "2000", None])
def test_non_finite_or_non_numbers_rejected(value):
    with pytest.raises(GearParameterError, match=r"intermediate_shaft = .* is not a finite number"):
        shipped_gear(intermediate_shaft=value)


def test_rack_motion_with_feedthrough_is_refused():
    """The gear needs rack_y and rack_vy as state outputs (it writes the
    rack force into A): a feedthrough on them is an error, not a silently
    wrong model."""
    ss = _fake_eq13()
    ss.D[ss.outputs.index("rack_vy"), 0] = 1.0
    with pytest.raises(GearParameterError, match="feedthrough"):
        with_steering_gear(ss, shipped_gear())


# ------------------------------------------------------------ the rows
#: A small fake Eq. 13 model: a rack of mass m_r on a spring k_r and a
#: damper d_r to the body, driven by a wheel force through a lever e and by
#: F_rack; states [y, v]; outputs rack_y, rack_vy and a "tie-rod force"
#: with feedthrough of both inputs (so that the gear must move its F_rack
#: part into C).
M_R, K_R, D_R, E = 12.0, 3.0e4, 40.0, 0.3
TIE = (5.0e3, 2.0, -0.4, 0.7)         # tie-rod force = a y + b v + c Fx + d F_rack


def _fake_eq13():
    A = np.array([[0.0, 1.0], [-K_R / M_R, -D_R / M_R]])
    B = np.array([[0.0, 0.0], [E / M_R, 1.0 / M_R]])
    C = np.array([[1.0, 0.0], [0.0, 1.0], [TIE[0], TIE[1]]])
    D = np.array([[0.0, 0.0], [0.0, 0.0], [TIE[2], TIE[3]]])
    return StateSpaceModel(A, B, C, D, ["Fx", "F_rack"], ["rack_y", "rack_vy", "tie_rod"],
                           ["y", "v"])


@pytest.mark.parametrize("behind", [True, False])
def test_gear_rows_equal_hand_computed_equations(behind):
    """On the fake model, for a state X = [y, v, theta_c, theta_c'] and
    inputs [Fx, T_col]: X' and every output equal the gear's equations
    evaluated by hand,

        T_i = k_i (g y - theta_c) + c_c (g v - theta_c')
        F_rack = -g T_i - c_r v
        m_r v' = -k_r y - d_r v + e Fx + F_rack
        J_c theta_c'' = T_i + T_col

    (each term a different number, so a wrong sign or a swapped entry
    shows)."""
    p = shipped_gear(column_inertia=0.02, intermediate_shaft=1800.0, c_factor=0.06,
                       column_damping=0.3, rack_damping=8000.0, rack_behind_axle=behind)
    ss = with_steering_gear(_fake_eq13(), p)
    assert ss.states == ["y", "v", "theta_c", "d(theta_c)/dt"]
    assert ss.inputs == ["Fx"] + [n for n, _, _ in GEAR_INPUTS] == ["Fx", "column_torque"]
    assert ss.outputs == ["rack_y", "rack_vy", "tie_rod"] + [n for n, _, _ in GEAR_OUTPUTS] \
        == ["rack_y", "rack_vy", "tie_rod", "column_angle", "column_rate", "F_rack"]
    y, v, th, om = 2e-3, -0.05, 0.17, 3.0
    fx, t_col = 150.0, 2.5
    g = (-1.0 if behind else 1.0) * 2 * math.pi / 0.06
    t_i = 1800.0 * (g * y - th) + 0.3 * (g * v - om)
    f_rack = -g * t_i - 8000.0 * v
    want_dx = [v, (-K_R * y - D_R * v + E * fx + f_rack) / M_R, om, (t_i + t_col) / 0.02]
    want_y = [y, v, TIE[0] * y + TIE[1] * v + TIE[2] * fx + TIE[3] * f_rack, th, om, f_rack]
    X, u = np.array([y, v, th, om]), np.array([fx, t_col])
    # Sums of a few terms of up to ~1e5: 1e-12 relative is round-off.
    np.testing.assert_allclose(ss.A @ X + ss.B @ u, want_dx, rtol=1e-12)
    np.testing.assert_allclose(ss.C @ X + ss.D @ u, want_y, rtol=1e-12)
    # The rack force is a state output: F_rack's feedthrough left with the
    # F_rack input, only the wheel force's remains.
    assert np.array_equal(ss.D, np.array([[0.0, 0.0]] * 2 + [[TIE[2], 0.0]] + [[0.0, 0.0]] * 3))


def test_gear_ratio_sign_leaves_the_rack_force_law():
    """F_rack as a function of the rack motion and the column contains g
    only through g^2 (rack terms) and g (column terms): flipping the rack
    side flips the column's share only."""
    a = with_steering_gear(_fake_eq13(), shipped_gear(rack_behind_axle=True))
    b = with_steering_gear(_fake_eq13(), shipped_gear(rack_behind_axle=False))
    fa, fb = a.C[a.outputs.index("F_rack")], b.C[b.outputs.index("F_rack")]
    np.testing.assert_array_equal(fa[:2], fb[:2])
    np.testing.assert_array_equal(fa[2:], -fb[2:])


# ------------------------------------------------------------ the cut
def _split_loop(sus, p):
    """Eq. 13 + gear (Suspension FMU) and the upper column (Steering FMU),
    closed through column_angle, column_rate -> Steering and column_torque
    -> Suspension.  States [x, theta_c, theta_c', theta_sw, theta_sw']."""
    aug = with_steering_gear(sus, _gear_of(p))
    up = st.upper_state_space(p)
    n, m = aug.A.shape[0], up.A.shape[0]
    # The gear's column outputs have no feedthrough: rows of C only.
    assert not np.any(aug.D[[aug.outputs.index("column_angle"),
                             aug.outputs.index("column_rate")]])
    col = np.vstack([aug.C[aug.outputs.index("column_angle")],
                     aug.C[aug.outputs.index("column_rate")]])     # u_up = col X
    it = up.outputs.index("column_torque")
    b = aug.B[:, aug.inputs.index("column_torque")]
    A = np.block([[aug.A + np.outer(b, up.D[it] @ col), np.outer(b, up.C[it])],
                  [up.B @ col, up.A]])
    Bw = np.vstack([aug.B[:, :-1], np.zeros((m, aug.B.shape[1] - 1))])   # wheel forces
    io = up.outputs.index("steering_torque")
    c_tq = np.concatenate([up.D[io] @ col, up.C[io]])
    c_toe = np.concatenate([aug.C[aug.outputs.index("toe_left")], np.zeros(m)])
    return A, Bw, c_tq, c_toe, n


def _whole_loop(sus, p):
    """Eq. 13 and the whole column driven by the rack (the reference),
    closed through rack_y, rack_vy -> column and F_rack -> Eq. 13.  States
    [x, theta_c, theta_sw, theta_c', theta_sw']."""
    full = st.state_space(p)
    ir = sus.inputs.index("F_rack")
    rack = np.vstack([sus.C[sus.outputs.index("rack_y")], sus.C[sus.outputs.index("rack_vy")]])
    iF = full.outputs.index("F_rack")
    b = sus.B[:, ir]
    A = np.block([[sus.A + np.outer(b, full.D[iF] @ rack), np.outer(b, full.C[iF])],
                  [full.B @ rack, full.A]])
    keep = [j for j in range(len(sus.inputs)) if j != ir]
    Bw = np.vstack([sus.B[:, keep], np.zeros((4, len(keep)))])
    io = full.outputs.index("steering_torque")
    c_tq = np.concatenate([full.D[io] @ rack, full.C[io]])
    # Eq. 13's toe has no feedthrough of F_rack (a position): C row only.
    assert sus.D[sus.outputs.index("toe_left"), ir] == 0.0
    c_toe = np.concatenate([sus.C[sus.outputs.index("toe_left")], np.zeros(4)])
    return A, Bw, c_tq, c_toe


@pytest.fixture(scope="module")
def eq13():
    return state_space_matrices(build_suspension(None, "rolling"))


@pytest.mark.parametrize("params", [{}, VARIANT], ids=["default", "variant"])
def test_two_halves_equal_the_whole_column(eq13, params):
    """The cut at the torsion bar changes nothing physically: with the
    states reordered the two closed loops are the same matrix, their
    eigenvalues agree to 1e-9 relative, and so does the frequency response
    from a wheel force (Fy_left) to the steering torque and to the toe.

    Tolerances: the matrices are assembled from the same numbers along two
    different routes (gear rows vs the whole column's rows), so they agree
    to round-off (1e-12 of each row's scale).  Eigenvalues of a 50x50
    non-normal matrix spanning 0.08 to 1e4 1/s: 1e-9 relative (measured
    4e-11).  Frequency responses: solves with (s I - A) whose condition
    reaches ~1e8 at low frequency: 1e-8 relative (measured 6e-13)."""
    p = shipped_steering(**params)
    A1, B1, tq1, toe1, n = _split_loop(eq13, p)
    A2, B2, tq2, toe2 = _whole_loop(eq13, p)
    # split [x, th_c, om_c, th_sw, om_sw] -> whole [x, th_c, th_sw, om_c, om_sw]
    perm = list(range(n - 2)) + [n - 2, n, n - 1, n + 1]
    P = np.eye(n + 2)[perm]
    A1p = P @ A1 @ P.T
    scale = np.abs(A2).max(axis=1, keepdims=True)
    assert np.all(np.abs(A1p - A2) <= 1e-12 * scale)
    np.testing.assert_allclose(P @ B1, B2, rtol=0, atol=1e-15 * np.abs(B2).max())

    e1, e2 = np.linalg.eigvals(A1), np.linalg.eigvals(A2)
    cost = np.abs(e1[:, None] - e2[None, :]) / np.abs(e2)[None, :]
    r, c = linear_sum_assignment(cost)
    assert cost[r, c].max() < 1e-9
    assert e2.real.max() < 0                                # stable

    # The whole-column closed-form FRF also pins the rack-driven part.
    j = 1  # Fy_left
    assert eq13.inputs[j] == "Fy_left"
    for f in (0.5, 3.0, 8.6, 15.0, 40.0, 104.0, 300.0):
        s = 2j * math.pi * f
        x1 = np.linalg.solve(s * np.eye(n + 2) - A1, B1[:, j])
        x2 = np.linalg.solve(s * np.eye(n + 2) - A2, B2[:, j])
        for a, b, label in ((tq1 @ x1, tq2 @ x2, "steering_torque"),
                            (toe1 @ x1, toe2 @ x2, "toe_left")):
            assert abs(b) > 0, (label, f)
            assert abs(a / b - 1.0) < 1e-8, (label, f, a, b)


def test_steering_torque_of_the_split_equals_the_closed_form_column(eq13):
    """Second method for the split: the upper column's steering torque for
    the lower-column angle the split loop produces equals the whole
    column's closed-form response (:func:`steering.frequency_response`,
    per unit rack travel) times the rack travel of the same loop."""
    p = shipped_steering(**VARIANT)
    A1, B1, tq1, _, n = _split_loop(eq13, p)
    aug = with_steering_gear(eq13, _gear_of(p))
    c_y = np.concatenate([aug.C[aug.outputs.index("rack_y")], np.zeros(2)])
    f = np.array([2.0, 8.6, 20.0, 60.0])
    H = st.frequency_response(p, f)["steering_torque"]
    for fk, hk in zip(f, H):
        s = 2j * math.pi * fk
        x = np.linalg.solve(s * np.eye(n + 2) - A1, B1[:, 1])
        # Closed-form 2-DOF vs a 50-state solve: 1e-8 covers the solve.
        assert tq1 @ x == pytest.approx(hk * (c_y @ x), rel=1e-8), fk
