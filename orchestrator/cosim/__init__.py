"""Generic FMI 2.0 co-simulation: the system description, SSP import/export,
the fixed-step master, the FMU build cache, atomic files and task
distribution.  Nothing here knows the shimmy system.
"""
