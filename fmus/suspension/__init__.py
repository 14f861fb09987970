"""Suspension physics (no pythonfmu here): multibody core, McPherson model,
K&C, modal analysis, Eq. 13 state-space."""
