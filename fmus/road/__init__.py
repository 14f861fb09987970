"""Road physics (no pythonfmu here): ISO 8608 two-track random road and the
vehicle speed profile; ``fmu.py`` is the FMU slave."""
