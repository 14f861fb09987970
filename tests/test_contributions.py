"""Modal contributions of the rolling system: the modal terms sum to the
frequency response computed independently (python-control's state-space
evaluation), the shares sum to one, a closed-form two-mode system, and the
unbalance decomposition agrees with the run-up's linear order response."""

import math

import control
import numpy as np
import pytest

from orchestrator.analysis.contributions import (
    ContributionError,
    modal_contributions,
    modal_terms,
    unbalance_contributions,
)
from orchestrator.analysis.monolithic import label, linear_system
from orchestrator.shimmy.system import case_parameters


@pytest.fixture(scope="module")
def fx_torque():
    return modal_contributions(speed_kmh=110.0, output="steering.steering_torque",
                               band_hz=(1.0, 50.0), points=400)


def test_terms_sum_to_the_state_space_response(fx_torque):
    """Sum of modal terms + D against control.frequency_response, which
    solves (sI - A) x = B at each frequency without an eigendecomposition.
    1e-9 relative to the peak: the expansion's round-off is about
    cond(V) * eps (cond(V) < 1e8 is enforced), measured 1e-12 here."""
    r = fx_torque
    sys = linear_system(None, case_parameters(speed_kmh=110.0), speed=110.0 / 3.6,
                        outputs=["steering.steering_torque"])
    i = sys.input_labels.index(label("tire_left.Fx_ext"))
    one = control.ss(sys.A, sys.B[:, [i]], sys.C, sys.D[:, [i]])
    ref = np.asarray(control.frequency_response(one, 2 * math.pi * r["f_hz"]).complex).ravel()
    mine = sum(m["term"] for m in r["modes"])
    assert np.max(np.abs(mine - ref)) <= 1e-9 * np.max(np.abs(ref))
    assert np.max(np.abs(r["total"] - ref)) <= 1e-9 * np.max(np.abs(ref))


def test_shares_sum_to_one(fx_torque):
    total = sum(m["share"] for m in fx_torque["modes"]) + fx_torque["direct_share"]
    assert total == pytest.approx(1.0, abs=1e-12)
    # the steering torque has no direct feedthrough from a wheel force
    assert fx_torque["direct_share"] == 0.0


def test_closed_form_two_modes():
    """Two decoupled damped oscillators driven by one unit force, output the
    sum of their positions: each mode's term is exactly its own
    oscillator's receptance 1 / (m_i s^2 + c_i s + k_i)."""
    m1, c1, k1 = 1.0, 0.4, 100.0
    m2, c2, k2 = 2.0, 1.0, 900.0
    A = np.array([[0, 1, 0, 0], [-k1 / m1, -c1 / m1, 0, 0],
                  [0, 0, 0, 1], [0, 0, -k2 / m2, -c2 / m2]])
    B = np.array([0, 1 / m1, 0, 1 / m2])
    C = np.array([1.0, 0, 1.0, 0])
    f = np.linspace(0.1, 10, 50)
    lam, terms, d = modal_terms(A, B, C, 0.0, f)
    s = 2j * math.pi * f
    h1 = 1 / (m1 * s ** 2 + c1 * s + k1)
    h2 = 1 / (m2 * s ** 2 + c2 * s + k2)
    # modes ordered by |lambda|: sqrt(k1/m1) = 10 < sqrt(k2/m2) = 21.2 rad/s
    assert np.abs(lam) == pytest.approx([10.0, math.sqrt(450.0)], rel=1e-12)
    assert np.max(np.abs(terms[0] - h1)) <= 1e-12 * np.max(np.abs(h1))
    assert np.max(np.abs(terms[1] - h2)) <= 1e-12 * np.max(np.abs(h2))
    assert d == 0.0


def test_unbalance_total_equals_the_runup_order_response():
    """Independent path: orchestrator.studies.runup.linear_order_response
    evaluates |H_z - j H_x| times the rotating force on its own system."""
    from orchestrator.studies.runup import (
        ACCEL,
        effective_unbalance,
        linear_order_response,
    )

    v = 107.7
    u = unbalance_contributions(speed_kmh=v)
    ref = linear_order_response(None, unbalance_g=40.0, speeds_kmh=[v], residual_g=0.0,
                                outputs=(ACCEL,))[ACCEL][0]
    from orchestrator.shimmy.parameters import component_parameters

    p = component_parameters("Tire")
    r_roll, r_u = float(p["tire.rolling_radius_m"]), float(p["unbalance.radius_m"])
    m_eff, _ = effective_unbalance(40.0, 0.0)
    W = v / 3.6 / r_roll
    assert u["frequency_hz"] == pytest.approx(W / (2 * math.pi), rel=1e-12)
    F = 1e-3 * m_eff * r_u * W * W
    assert F * abs(u["total"][0]) == pytest.approx(ref, rel=1e-9)
    assert sum(m["share"] for m in u["modes"]) + u["direct_share"] == pytest.approx(1.0,
                                                                                    abs=1e-12)


def test_bad_requests_are_named():
    with pytest.raises(ContributionError, match="band_hz"):
        modal_contributions(band_hz=(18.0, 13.0))
    with pytest.raises(ContributionError, match="not an input"):
        modal_contributions(input_weights={"tire_left.nothing": 1.0})
    with pytest.raises(ContributionError, match="speed_kmh"):
        unbalance_contributions(speed_kmh=float("inf"))
    with pytest.raises(ContributionError, match="side"):
        unbalance_contributions(side="middle")
