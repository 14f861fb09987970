"""Atomic result-file writes (fmus.framework.files, re-exported by
orchestrator.cosim.files): permissions, replacement and clean failure."""

import os
import stat

import pytest

from fmus.framework.files import atomic_write, atomic_write_bytes, atomic_write_text
from orchestrator.cosim import files as cosim_files


def _mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.mark.parametrize("umask,expected", [
    (0o022, 0o644),  # the usual umask: rw-r--r--, not mkstemp's 0o600
    (0o077, 0o600),  # a private umask is respected
    (0o000, 0o644),  # no umask: still not executable or world-writable
])
def test_result_file_gets_0644_masked_by_the_umask(tmp_path, umask, expected):
    old = os.umask(umask)
    try:
        path = atomic_write_text(tmp_path / "out" / "r.json", "{}\n")
    finally:
        os.umask(old)
    assert _mode(path) == expected


def test_replaces_the_old_file_with_exactly_the_new_content(tmp_path):
    path = tmp_path / "r.csv"
    path.write_text("old\n")
    atomic_write_text(path, "a,b\r\n1,2\n")  # newlines as given
    assert path.read_bytes() == b"a,b\r\n1,2\n"
    atomic_write_bytes(path, b"\x89PNG")
    assert path.read_bytes() == b"\x89PNG"
    assert os.listdir(tmp_path) == ["r.csv"]  # no temporary file left


def test_a_failing_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "r.png"
    path.write_bytes(b"old")

    def write(tmp):
        with open(tmp, "wb") as fh:
            fh.write(b"half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        atomic_write(path, write, ".png")
    assert path.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["r.png"]


def test_the_orchestrator_uses_the_one_implementation():
    assert cosim_files.atomic_write is atomic_write
    assert cosim_files.atomic_write_text is atomic_write_text
