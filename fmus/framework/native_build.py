"""Placeholder replaced by the native loader build (see build.py)."""


def loader_entries(raw_fmu, model):
    return {}, {}, ()
