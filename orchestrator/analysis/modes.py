"""Modal analysis of the suspension in a condition (the paper's Table 1
modes): the 48-coordinate model built and analysed by coordinate
partitioning, see :mod:`fmus.suspension.modal`.

The suspension alone is passive in both conditions (springs, bushings and
the damper; the tire's rolling forces are not in it), so every damped mode
has ``zeta >= 0`` and a finite natural frequency: ``x' = A x`` with
``A = [0 I; -M^-1 K  -M^-1 C]``, ``M > 0``, ``K, C >= 0`` has no eigenvalue
with a positive real part.  :func:`check_passive` refuses a result that
breaks this (a numerically ill-conditioned data set, e.g. inertias near
zero) instead of printing it.
"""

from __future__ import annotations

import math

__all__ = ["ModesError", "compute", "check_passive", "DAMPING_TOLERANCE"]

#: Most negative damping ratio [-] still read as zero (round-off of an
#: undamped mode in the eigen-solution).
DAMPING_TOLERANCE = 1e-6


class ModesError(ValueError):
    """A modal result that a passive system cannot have (negative damping,
    non-finite frequency); the message names the mode."""


def compute(vehicle: dict, condition: str):
    """Build the suspension in ``condition`` (``standing``, ``rolling``) and
    return ``(suspension, modal result)``."""
    from fmus.suspension.mcpherson import build_suspension
    from fmus.suspension.modal import modal_analysis

    sus = build_suspension(vehicle, condition)
    return sus, modal_analysis(sus)


def check_passive(modes, source: str = "the vehicle data set") -> None:
    """Raise :class:`ModesError` naming the first mode of ``modes`` (objects
    with ``frequency_hz``, ``damping_ratio``, ``label``, ``phase``; numbered
    from 1) whose frequency [Hz] is not finite or whose damping ratio [-] is
    below ``-DAMPING_TOLERANCE``: impossible on the passive suspension."""
    for i, m in enumerate(modes, start=1):
        f, z = float(m.frequency_hz), float(m.damping_ratio)
        name = f"mode {i} ({m.label} {m.phase}, {f:.4g} Hz)"
        if not math.isfinite(f) or not math.isfinite(z):
            raise ModesError(f"{source}: {name} has a non-finite frequency or damping: the "
                             "model is singular (check the masses and inertias)")
        if z < -DAMPING_TOLERANCE:
            raise ModesError(f"{source}: {name} has damping ratio {z:.3g} on a passive "
                             "system: the eigen-solution is ill-conditioned (check the "
                             "masses and inertias, e.g. inertia_kgm2 near zero)")
