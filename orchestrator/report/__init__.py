"""Presentation only: the self-contained HTML report, its sections and the
plots.
"""
