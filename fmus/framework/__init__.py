"""Shared FMU machinery: variable table, slave base, build and
modelDescription completion, native loader.  Shipped inside every FMU
(except the build modules)."""
