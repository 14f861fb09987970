"""Shared fixtures: the FMUs are built once per test session from the
working tree, into a temporary folder, exactly as `shimmy build-fmus` does."""

import importlib.util

import pytest

from fmus.framework.build import SPECS, build_fmu


def _available(model):
    return importlib.util.find_spec(f"fmus.{SPECS[model].folder}.fmu") is not None


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """Folder with every FMU whose slave exists, built with the native loader."""
    out = tmp_path_factory.mktemp("fmus")
    for model in SPECS:
        if _available(model):
            build_fmu(model, out)
    return out


@pytest.fixture(scope="session")
def fmu_paths(fmu_dir):
    """Model name -> path of the built FMU."""
    return {m: fmu_dir / f"{m}.fmu" for m in SPECS if (fmu_dir / f"{m}.fmu").exists()}
