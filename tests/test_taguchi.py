"""Taguchi arrays and ANOVA against a published worked example and
closed-form cases."""

import math

import numpy as np
import pytest

from orchestrator.analysis.taguchi import (
    TaguchiError,
    analyze,
    is_orthogonal,
    l9,
    l27,
    sn_ratio,
)


def test_l27_shape_levels_and_orthogonality():
    a = l27()
    assert a.shape == (27, 13)
    assert set(np.unique(a)) == {1, 2, 3}
    assert is_orthogonal(a)
    # every column balanced: 9 runs per level
    for j in range(13):
        assert sorted(np.bincount(a[:, j])[1:]) == [9, 9, 9]
    # first three columns enumerate the 27 (a, b, c) combinations... a, b, c
    # are columns 1, 2, 5 of the generator.
    assert len({tuple(r) for r in a[:, [0, 1, 4]]}) == 27


def test_is_orthogonal_detects_a_broken_array():
    a = l27()
    k = int(np.flatnonzero(a[:, 3] != a[0, 3])[0])
    a[0, 3], a[k, 3] = a[k, 3], a[0, 3]
    assert not is_orthogonal(a)


def test_l9_is_the_standard_array():
    expected = np.array([[1, 1, 1, 1], [1, 2, 2, 3], [1, 3, 3, 2], [2, 1, 2, 2], [2, 2, 3, 1],
                         [2, 3, 1, 3], [3, 1, 3, 3], [3, 2, 1, 2], [3, 3, 2, 1]])
    np.testing.assert_array_equal(l9(), expected)
    assert is_orthogonal(l9())


def test_published_example_yang_el_haik():
    """K. Yang and B. El-Haik, *Design for Six Sigma: A Roadmap for Product
    Development*, McGraw-Hill 2003, section 13.4 (pp. 486-487): an L9 with
    factors A, B, C in columns 1, 2, 4 and responses 8, 12, 9, 11, 12, 15,
    21, 18, 20.  Published ANOVA (MINITAB): SS_A 158.000, SS_B 2.667,
    SS_C 18.667, error 0.667 on 2 dof, total 180.000; percentage
    contribution A 87.78, C 10.37, B 1.48."""
    y = [8, 12, 9, 11, 12, 15, 21, 18, 20]
    res = analyze(l9(), y, goal="larger", on="raw", factor_names=["A", "B", None, "C"],
                  pool=False)
    rows = {r["factor"]: r for r in res.anova}
    # Printed values have 3 decimals: compare at that resolution.
    for name, ss in (("A", 158.000), ("B", 2.667), ("C", 18.667), ("error", 0.667),
                     ("total", 180.000)):
        assert rows[name]["ss"] == pytest.approx(ss, abs=5e-4)
    assert rows["error"]["dof"] == 2 and rows["total"]["dof"] == 8
    assert rows["A"]["variance"] == pytest.approx(79.000, abs=5e-4)
    for name, pct in (("A", 87.78), ("C", 10.37), ("B", 1.48)):
        assert 100 * rows[name]["contribution_raw"] == pytest.approx(pct, abs=5e-3)
    assert rows["A"]["f"] == pytest.approx(79.0 / (2.0 / 3.0 / 2.0))
    assert res.optimum["A"] == 3  # larger is better: A3 mean 59/3


def test_smaller_the_better_sn_closed_form():
    y = np.array([[1.0, 3.0], [2.0, 2.0]])
    np.testing.assert_allclose(sn_ratio(y, "smaller"),
                               [-10 * math.log10(5.0), -10 * math.log10(4.0)])
    np.testing.assert_allclose(sn_ratio([[2.0]], "larger"), [20 * math.log10(2.0)])
    with pytest.raises(TaguchiError):
        sn_ratio([[1.0]], "nominal")


def test_additive_model_prediction_is_exact():
    """A noiseless additive model: with every factor significant (no
    pooling) the predicted S/N at the optimum equals the model's value at
    that combination, exactly."""
    rng = np.random.default_rng(3)
    arr = l27()
    effects = rng.normal(size=(13, 3))
    effects -= effects.mean(axis=1, keepdims=True)
    eta = 20.0 + np.array([sum(effects[j, arr[i, j] - 1] for j in range(13))
                           for i in range(27)])
    y = 10 ** (-eta / 20.0)  # a response whose smaller-the-better S/N is eta
    res = analyze(arr, y, goal="smaller", pool=False)
    np.testing.assert_allclose(res.sn, eta, rtol=1e-12)
    best = {chr(65 + j): int(np.argmax(effects[j])) + 1 for j in range(13)}
    assert res.optimum == best
    assert res.predicted == pytest.approx(20.0 + effects.max(axis=1).sum(), rel=1e-12)


def test_pooling_keeps_the_strong_factors():
    """Strong effects on C, J, L, M (like the paper's) plus small noise: the
    four stay significant, every unpooled factor ends with F >= 4, every
    pooled one has no F, and the dof add up.  (Which noise columns survive
    is chance: pooling up from the smallest SS biases V_e low.)"""
    rng = np.random.default_rng(7)
    arr = l27()
    strong = {"C": 2, "J": 9, "L": 11, "M": 12}
    eta = np.full(27, 18.0)
    for j in strong.values():
        eta += np.array([-1.5, 0.5, 1.0])[arr[:, j] - 1]
    eta += rng.normal(scale=0.05, size=27)
    res = analyze(arr, 10 ** (-eta / 20.0), goal="smaller", pool=True)
    assert set(strong) <= set(res.significant)
    factors = [r for r in res.anova if r["factor"] not in ("error", "total")]
    for row in factors:
        if row["pooled"]:
            assert math.isnan(row["f"])
        else:
            assert row["f"] >= 4.0
    assert res.error_dof == 26 - 2 * len(res.significant)
    assert res.confidence_interval > 0
    contrib = sum(r["contribution"] for r in factors if not r["pooled"])
    err = next(r for r in res.anova if r["factor"] == "error")["contribution"]
    assert contrib + err == pytest.approx(1.0)
    # Pooling was necessary and happened.
    assert sum(r["pooled"] for r in factors) >= 1


def test_pooling_with_all_columns_assigned_needs_pooling_first():
    """13 factors on L27 use all 26 dof: the smallest SS is pooled first."""
    rng = np.random.default_rng(11)
    res = analyze(l27(), rng.uniform(1, 2, size=27), pool=True)
    assert res.error_dof > 0
    assert any(r["pooled"] for r in res.anova)


@pytest.mark.parametrize("bad", [
    dict(array=np.zeros((27, 13), int), responses=np.ones(27)),
    dict(array=l27(), responses=np.ones(26)),
    dict(array=l27(), responses=np.full(27, np.nan)),
    dict(array=l27(), responses=np.ones(27), on="log"),
    dict(array=l27(), responses=np.ones(27), goal="medium"),
])
def test_bad_input_raises(bad):
    with pytest.raises(TaguchiError):
        analyze(**bad)
