"""The time plot's envelope decimation of long records keeps every extreme
in time order (what a figure-resolution line shows), and leaves short
records untouched."""

import numpy as np

from orchestrator.commands.run import _envelope


def test_short_record_is_untouched():
    t = np.arange(100) * 1e-3
    y = np.cos(t)
    tt, yy = _envelope(t, y)
    assert tt is t and yy is y


def test_long_record_keeps_the_extremes_of_every_bin():
    rng = np.random.default_rng(3)
    t = np.arange(120001) * 1e-3
    y = np.sin(2 * np.pi * 15 * t) + 0.1 * rng.standard_normal(t.size)
    tt, yy = _envelope(t, y, max_points=4000)
    assert len(tt) <= 4000 + 2 * (t.size // 2000)
    assert np.all(np.diff(tt) >= 0)
    k = -(-t.size // 2000)
    m = t.size // k
    bins = y[:m * k].reshape(m, k)
    assert np.array_equal(np.sort(yy[:2 * m].reshape(m, 2), axis=1),
                          np.column_stack([bins.min(axis=1), bins.max(axis=1)]))
    # every sample point is a real sample
    assert np.all(np.isin(tt, t))
