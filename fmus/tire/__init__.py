"""Tire FMU: linear rolling tire with relaxation lengths, wheel spin and
wheel-order excitation (unbalance, radial force variation)."""
