"""Broadband identification signal: a random-phase multisine.

``F(t) = A sqrt(2 / N) sum_k cos(2 pi f_k t + phi_k)``, ``f_k = k / T_p`` for
the ``N`` lines with ``f_min <= f_k <= f_max``, phases ``phi_k`` uniform
from ``numpy.random.default_rng(seed)``.  Its RMS is ``A`` [N], its spectrum
flat over the band, and it is periodic with period ``T_p`` [s], so a
Welch estimate over whole periods has no leakage.  ``F_left``/``F_right``
follow the pattern ``left`` (1, 0), ``right`` (0, 1), ``in_phase`` (1, 1)
or ``anti_phase`` (1, -1).  Plain numpy; never imports pythonfmu.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["PATTERNS", "Multisine", "ExcitationError"]

PATTERNS = {"left": (1.0, 0.0), "right": (0.0, 1.0), "in_phase": (1.0, 1.0),
            "anti_phase": (1.0, -1.0)}


class ExcitationError(ValueError):
    """Invalid signal parameters (the message names the parameter)."""


class Multisine:
    """Random-phase multisine.

    Parameters
    ----------
    rms : float
        RMS amplitude A [N].
    f_min, f_max : float
        Band [Hz], 0 < f_min < f_max.
    period : float
        Period T_p [s] (line spacing 1 / T_p).
    seed : int
        Phase seed.
    """

    def __init__(self, rms=100.0, f_min=1.0, f_max=60.0, period=4.096, seed=1):
        if not (math.isfinite(rms) and rms >= 0):
            raise ExcitationError(f"rms = {rms!r} N: allowed >= 0")
        if not (0 < f_min < f_max):
            raise ExcitationError(f"f_min = {f_min!r}, f_max = {f_max!r} Hz: allowed "
                                  "0 < f_min < f_max")
        if not period > 0:
            raise ExcitationError(f"period = {period!r} s: allowed > 0")
        k = np.arange(math.ceil(f_min * period), math.floor(f_max * period) + 1)
        if len(k) == 0:
            raise ExcitationError("no spectral line in [f_min, f_max]: make period longer")
        self.f = k / period
        self.phi = np.random.default_rng(int(seed)).uniform(0, 2 * np.pi, len(k))
        self.scale = rms * math.sqrt(2.0 / len(k))
        self.w = 2 * np.pi * self.f

    def __call__(self, t):
        """Signal [N] at time(s) ``t`` [s]."""
        t = np.asarray(t, dtype=float)
        return self.scale * np.cos(np.multiply.outer(t, self.w) + self.phi).sum(axis=-1)
