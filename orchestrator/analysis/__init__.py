"""Analyses on the assembled linear model (no FMUs, no pythonfmu): the
monolithic reference, transfer paths, stability map, modes and the Taguchi
arrays, S/N and ANOVA.
"""
