"""Modal analysis of the suspension in a condition (the paper's Table 1
modes): the 48-coordinate model built and analysed by coordinate
partitioning, see :mod:`fmus.suspension.modal`."""

from __future__ import annotations


def compute(vehicle: dict, condition: str):
    """Build the suspension in ``condition`` (``standing``, ``rolling``) and
    return ``(suspension, modal result)``."""
    from fmus.suspension.mcpherson import build_suspension
    from fmus.suspension.modal import modal_analysis

    sus = build_suspension(vehicle, condition)
    return sus, modal_analysis(sus)
