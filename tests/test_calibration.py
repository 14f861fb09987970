"""The shipped vehicle reproduces the seed paper's Table 1 and is the
calibration routine's own output (a fixed point of it)."""

import pytest

from fmus.suspension.calibrate import TABLE1, calibrate, table1_deviation
from fmus.suspension.vehicle import default_vehicle


def test_table1_within_5_percent_with_labels():
    """Issue target: each of the six Table 1 modes within +-5 % of the
    paper's theoretical column, found by its label and phase."""
    dev = table1_deviation(default_vehicle())
    assert set(dev) == set(TABLE1)
    for key, (fm, ft, d) in dev.items():
        assert abs(d) <= 0.05, f"{key}: model {fm:.3f} Hz vs paper {ft} Hz ({100 * d:+.2f} %)"


def test_shipped_default_is_calibration_output():
    """Re-running the calibration from the shipped data set must not move
    the parameters (tolerance 2 %: the optimizer stops at xtol 1e-8 on log
    values, but a flat valley may let it drift slightly)."""
    v = default_vehicle()
    _, report = calibrate(v, max_nfev=50)
    for name, (start, end) in report["parameters"].items():
        assert end == pytest.approx(start, rel=0.02), name
    for key, m in report["modes"].items():
        assert abs(m["deviation"]) <= 0.05, key
