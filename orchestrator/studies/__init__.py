"""Studies that reproduce the seed paper's experiments with the co-simulation
(issue 3): :mod:`.runup` (chassis-dynamometer run-up with unbalance masses,
Figures 3-5; the 120 km/h ISO D case, Figure 10)."""
