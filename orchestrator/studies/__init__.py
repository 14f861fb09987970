"""Studies that reproduce the seed paper's experiments with the co-simulation:
:mod:`.runup` (chassis-dynamometer run-up with unbalance masses, Figures 3-5;
the 120 km/h ISO D case, Figure 10) and :mod:`.taguchi_study` (Taguchi
L27 of 13 suspension factors, section 5).  Studies compute and return data;
their plots are drawn by :mod:`orchestrator.report`."""
