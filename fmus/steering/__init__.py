"""Steering FMU: linear steering column driven by the rack."""
