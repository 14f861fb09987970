"""Excitation FMU: broadband force signals for identification."""
