"""Shared fixtures: the FMUs are built once per test session from the
working tree, into a temporary folder, exactly as `shimmy build-fmus` does."""

import pytest

from fmus.framework.build import SPECS, build_fmu


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """Folder with every FMU of the project, built with the native loader
    (a model that does not build fails every test that uses it)."""
    out = tmp_path_factory.mktemp("fmus")
    for model in SPECS:
        build_fmu(model, out)
    return out


@pytest.fixture(scope="session")
def fmu_paths(fmu_dir):
    """Model name -> path of the built FMU."""
    return {m: fmu_dir / f"{m}.fmu" for m in SPECS}
