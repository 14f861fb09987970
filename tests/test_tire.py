"""Plain physics of the Tire FMU (fmus/tire/tire.py), no FMU involved:
closed-form 2x2 exponential, linearize() structure and signs, the FMU's
table against the physics' names, README table up to date."""

import math

import numpy as np
import pytest
from scipy.linalg import expm

from fmus.framework.build import FMUS_DIR
from fmus.framework.docs import render
from fmus.tire import tire
from fmus.tire.fmu import Tire
from fmus.tire.interface import DEFAULTS, VARIABLES


@pytest.mark.parametrize("a,r,b,h", [
    (43.5, 0.313, 2100.0, 1e-3),    # 120 km/h, shipped data: underdamped
    (0.0, 0.313, 2100.0, 1e-3),     # standstill: undamped
    (0.0, 0.313, 2100.0, 0.37),     # long step, many periods
    (2 * math.sqrt(0.313 * 2100.0), 0.313, 2100.0, 1e-3),  # critically damped
    (2 * math.sqrt(0.313 * 2100.0) * (1 + 1e-9), 0.313, 2100.0, 0.05),
    (500.0, 0.313, 2100.0, 1e-3),   # overdamped
    (500.0, 0.313, 2100.0, 2.0),    # overdamped, long step (no overflow)
    (43.5, 0.313, 0.0, 1e-2),       # no spin stiffness
    (1e-7, 0.3, 1e-6, 1e-4),        # tiny everything (series branch)
])
def test_expm2_equals_scipy_expm(a, r, b, h):
    ref = expm(np.array([[-a, r], [-b, 0.0]]) * h)
    got = np.array(tire.expm2(a, r, b, h)).reshape(2, 2)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-14 * np.abs(ref).max())


def test_fmu_variable_table_matches_physics_tables():
    """The FMU declares exactly the physics' inputs, outputs and parameters;
    ``side`` is an Integer in the FMU (1 = left, 2 = right: FMPy's SSP
    master cannot set String parameters), the physics' String otherwise."""
    names = [v.name for v in VARIABLES]
    assert names == ([n for n, *_ in tire.INPUTS] + [n for n, *_ in tire.OUTPUTS]
                     + list(tire.PARAMETER_NAMES))
    side = next(v for v in VARIABLES if v.name == "side")
    assert (side.kind, side.min, side.max, side.start) == ("Integer", 1, 2, 1)
    assert DEFAULTS["side"] == "left" and tire.SIDES == ("left", "right")
    # The shipped case: 40 g on the left wheel, the right one balanced.
    assert (DEFAULTS["unbalance_mass_left"], DEFAULTS["unbalance_mass_right"]) == (40.0, 0.0)


def test_missing_parameter_is_an_error():
    """The physics has no defaults of its own: a parameter left out is named."""
    p = {k: v for k, v in DEFAULTS.items() if k != "tire.rolling_radius_m"}
    with pytest.raises(tire.TireError, match="missing tire parameters: tire.rolling_radius_m"):
        tire.linearize(p, 10.0)


def test_direct_dependencies_equal_the_d_sparsity():
    """The declared feedthrough is the linear model's D pattern, with the
    unbalance inputs standing for speed and acceleration."""
    lin = tire.linearize(DEFAULTS, 30.0)
    exo = set(tire.EXOGENOUS)
    for i, out in enumerate(lin.outputs):
        deps = set()
        for j in np.flatnonzero(lin.D[i]):
            name = lin.inputs[j]
            if name in exo:
                if name != "F_rfv":  # F_rfv depends on the wheel angle (a state) only
                    deps |= {"speed", "acceleration"}
            else:
                deps.add(name)
        assert deps == set(tire.DIRECT_DEPENDENCIES[out]), out
    s = Tire(instance_name="t")
    s._do_setup({n: s.values[n] for n in s.parameters})
    assert set(s.output_dependencies()) == set(s.outputs)
    assert "toe" not in sum(s.output_dependencies().values(), [])


@pytest.mark.parametrize("side,s", [("left", 1.0), ("right", -1.0)])
def test_linearize_steady_state_signs(side, s):
    """Steady state of the linear model (-C A^-1 B + D) at speed: toe-in
    gives an inward force C_alpha * toe, the aligning moment -t_p Fy, Mx
    = r_l Fy; a held x offset of a freely rolling wheel carries no force."""
    V = 120 / 3.6
    lin = tire.linearize({**DEFAULTS, "side": side}, V)
    G = lin.D - lin.C @ np.linalg.solve(lin.A, lin.B)
    O, I = lin.outputs.index, lin.inputs.index
    p = DEFAULTS
    r_l = (p["tire.unloaded_radius_m"]
           - p["tire.wheel_load_N"] / p["tire.vertical_stiffness_N_per_m"])
    fy = G[O("Fy"), I("toe")]
    assert fy == pytest.approx(-s * p["tire.cornering_stiffness_N_per_rad"], rel=1e-12)
    assert G[O("Mz"), I("toe")] == pytest.approx(-p["tire.pneumatic_trail_m"] * fy, rel=1e-12)
    assert G[O("Mx"), I("toe")] == pytest.approx(r_l * fy, rel=1e-12)
    assert abs(G[O("Fx"), I("x_wc")]) < 1e-6 * p["tire.longitudinal_stiffness_N_per_m"]
    assert abs(G[O("Fy"), I("y_wc")]) < 1e-6 * p["tire.lateral_stiffness_N_per_m"]
    assert G[O("Fz"), I("z_wc")] == -p["tire.vertical_stiffness_N_per_m"]
    # Rolling tire: every eigenvalue stable.
    assert np.linalg.eigvals(lin.A).real.max() < 0


def test_linearize_at_standstill_is_the_carcass():
    lin = tire.linearize({**DEFAULTS, "spin_mode": "locked"}, 0.0)
    assert lin.states == ("q", "y_c")
    assert np.all(np.isfinite(lin.A)) and np.all(lin.A == 0.0)
    O, I = lin.outputs.index, lin.inputs.index
    assert lin.D[O("Fx"), I("x_wc")] == -DEFAULTS["tire.longitudinal_stiffness_N_per_m"]
    assert lin.D[O("Fy"), I("y_wc")] == -DEFAULTS["tire.lateral_stiffness_N_per_m"]
    free = tire.linearize(DEFAULTS, 0.0)
    assert np.all(np.isfinite(free.A))
    w = np.sqrt(-np.linalg.eigvals(free.A[:2, :2]) ** 2)
    p = DEFAULTS
    r_l = (p["tire.unloaded_radius_m"]
           - p["tire.wheel_load_N"] / p["tire.vertical_stiffness_N_per_m"])
    J = p["parts.wheel.inertia_kgm2[2]"] + p["parts.tire.inertia_kgm2[2]"]
    wn = math.sqrt(p["tire.rolling_radius_m"] * r_l * p["tire.longitudinal_stiffness_N_per_m"] / J)
    np.testing.assert_allclose(w.real, wn, rtol=1e-10)


def test_bad_parameters_in_linearize():
    with pytest.raises(tire.TireError, match="tire.lateral_stiffness_N_per_m"):
        tire.linearize({**DEFAULTS, "tire.lateral_stiffness_N_per_m": -1.0}, 10.0)
    with pytest.raises(tire.TireError, match="side"):
        tire.linearize({**DEFAULTS, "side": "middle"}, 10.0)
    with pytest.raises(tire.TireError, match="speed"):
        tire.linearize(DEFAULTS, -1.0)
    with pytest.raises(tire.TireError, match="loaded radius"):
        tire.linearize({**DEFAULTS, "tire.wheel_load_N": 2e5}, 10.0)


def test_unbalance_excitation_closed_form():
    """40 g at 0.19 m, 120 km/h: |F| = m r (V/r_e)^2, at f = V / (2 pi r_e)."""
    V = 120 / 3.6
    t = np.linspace(0, 1, 1001)
    e = tire.unbalance_excitation({**DEFAULTS, "unbalance_mass_left": 40.0}, t, V)
    F = 0.040 * 0.19 * (V / 0.313) ** 2
    # |F| from sin^2 + cos^2 of the same angle: round-off only.
    np.testing.assert_allclose(np.hypot(e["F_unb_x"], e["F_unb_z"]), F, rtol=1e-13)
    np.testing.assert_allclose(e["wheel_angle"], V * t / 0.313, rtol=1e-15)


@pytest.mark.parametrize("side,left_g,right_g,want_g", [
    ("left", None, None, 40.0),     # defaults: the shipped case, 40 g on the left
    ("right", None, None, 0.0),     # ... and the right wheel balanced
    ("left", 25.0, 70.0, 25.0),     # each side takes its own mass, ignores the other
    ("right", 25.0, 70.0, 70.0),
])
def test_unbalance_mass_of_the_own_side(side, left_g, right_g, want_g):
    """A tire applies ``unbalance_mass_<side>`` and never the other side's:
    |F| = m r (V / r_e)^2 with m the mass of its side (zero force when that
    side is balanced)."""
    V = 100 / 3.6
    t = np.linspace(0, 0.5, 501)
    par = {**DEFAULTS, "side": side}
    if left_g is not None:
        par.update(unbalance_mass_left=left_g, unbalance_mass_right=right_g)
    e = tire.unbalance_excitation(par, t, V)
    p = DEFAULTS
    F = 1e-3 * want_g * p["unbalance.radius_m"] * (V / p["tire.rolling_radius_m"]) ** 2
    amp = np.hypot(e["F_unb_x"], e["F_unb_z"])
    if want_g == 0.0:
        assert np.all(amp == 0.0)
    else:
        np.testing.assert_allclose(amp, F, rtol=1e-13)   # round-off, as above


def test_negative_unbalance_mass_is_rejected():
    for name in ("unbalance_mass_left", "unbalance_mass_right"):
        with pytest.raises(tire.TireError, match=f"{name} = -1.0 is out of range"):
            tire.linearize({**DEFAULTS, name: -1.0}, 10.0)


def test_readme_table_is_up_to_date():
    path = FMUS_DIR / "tire" / "README.md"
    text = path.read_text()
    assert render(text, VARIABLES) == text, "run `python -m fmus.framework.docs Tire`"
