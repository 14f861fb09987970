"""Error types of the analyses, importable without the analyses'
numerical dependencies (the command line lists them before it runs
anything)."""

from __future__ import annotations

__all__ = ["MonolithicError"]


class MonolithicError(ValueError):
    """The case cannot be represented by the monolithic LTI model."""
