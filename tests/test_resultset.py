"""Result sets: the files of a run are published as one set, a second run
into the same folder is refused, an incomplete run never replaces a complete
set, and a process killed (SIGKILL) at any point leaves the folder with
either the old or the new complete set, and debris that the next run
removes.  The kills are real: a child process pauses at a named point
(SHIMMY_RESULTSET_PAUSE) and gets os.kill(pid, SIGKILL)."""

import json
import os
import signal
import subprocess
import sys
import textwrap

import pytest

from orchestrator.cosim import resultset
from orchestrator.cosim.resultset import PAUSE_ENV, ResultSet, ResultSetError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# The child writes a set whose two files carry the same tag: a mixed set
# (one file old, one new) is what the set publication must never show.
CHILD = textwrap.dedent("""
    import sys
    from orchestrator.cosim import resultset
    out, tag, exchange = sys.argv[1], sys.argv[2], sys.argv[3] == "1"
    if not exchange:
        resultset.exchange = lambda a, b: False
    with resultset.ResultSet(out) as rs:
        (rs.dir / "results.csv").write_text(tag)
        (rs.dir / "summary.json").write_text('{"tag": "%s"}' % tag)
        rs.publish(True)
""")


def write_set(out, tag):
    with ResultSet(out) as rs:
        (rs.dir / "results.csv").write_text(tag)
        (rs.dir / "summary.json").write_text(json.dumps({"tag": tag}))
        return rs.publish(True)


def tag_of(out):
    """The set's tag; fails on a mixed or missing set."""
    csv = (out / "results.csv").read_text()
    summ = json.loads((out / "summary.json").read_text())["tag"]
    assert csv == summ, f"mixed set: results.csv {csv!r}, summary.json {summ!r}"
    return csv


def debris(parent):
    return sorted(p.name for p in parent.iterdir()
                  if ".tmp-" in p.name or ".old-" in p.name)


def test_publish_replaces_the_set_as_a_whole(tmp_path):
    out = tmp_path / "run"
    assert write_set(out, "one") == out
    assert tag_of(out) == "one"
    (out / "time.png").write_text("one only")  # a file the next set lacks
    write_set(out, "two")
    assert tag_of(out) == "two"
    assert not (out / "time.png").exists()
    assert debris(tmp_path) == []


def test_incomplete_set_goes_beside_the_complete_one(tmp_path):
    out = tmp_path / "run"
    write_set(out, "good")
    with ResultSet(out) as rs:
        (rs.dir / "results.csv").write_text("partial")
        named = rs.final_path(rs.dir / "results.csv", complete=False)
        where = rs.publish(complete=False)
    assert named == str(where / "results.csv")
    assert tag_of(out) == "good"
    assert where.parent == tmp_path and where.name.startswith("run.incomplete-")
    assert (where / "results.csv").read_text() == "partial"
    assert debris(tmp_path) == []


def test_exception_in_the_block_keeps_the_old_set(tmp_path):
    out = tmp_path / "run"
    write_set(out, "good")
    with pytest.raises(KeyboardInterrupt):
        with ResultSet(out) as rs:
            (rs.dir / "results.csv").write_text("half")
            raise KeyboardInterrupt
    assert tag_of(out) == "good"
    assert debris(tmp_path) == []


def test_second_run_into_one_folder_is_refused(tmp_path):
    out = tmp_path / "run"
    with ResultSet(out) as rs:
        with pytest.raises(ResultSetError, match="another run is writing"):
            with ResultSet(out):
                pass
        (rs.dir / "summary.json").write_text("{}")
        rs.publish(True)
    with ResultSet(out):  # the lock is free again
        pass


def test_a_folder_of_other_files_is_not_replaced(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    with pytest.raises(ResultSetError, match="holds no result set"):
        with ResultSet(out):
            pass
    assert (out / "thesis.tex").read_text() == "precious"
    assert debris(tmp_path) == []


def test_final_path_names_the_published_file(tmp_path):
    out = tmp_path / "run"
    with ResultSet(out) as rs:
        assert rs.final_path(rs.dir / "a" / "b.png") == str(out / "a" / "b.png")
        assert rs.target(True) == out and rs.target(False) == rs.incomplete


def _kill_at(out, point, exchange):
    """Start the child that publishes set "new", SIGKILL it at ``point``."""
    env = dict(os.environ, PYTHONPATH=ROOT, **{PAUSE_ENV: point})
    p = subprocess.Popen([sys.executable, "-c", CHILD, str(out), "new", exchange],
                         env=env, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        line = p.stderr.readline()  # blocks until the child pauses
        assert line.strip() == f"resultset: paused at {point}", line
        os.kill(p.pid, signal.SIGKILL)
        assert p.wait(timeout=30) == -signal.SIGKILL
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        p.stderr.close()


@pytest.mark.parametrize("point, exchange, seen", [
    ("before-swap", "1", "old"),
    ("after-swap", "1", "new"),
    ("before-swap", "0", "old"),
    ("between-renames", "0", None),   # the documented window of the fallback
    ("after-swap", "0", "new"),
])
def test_kill_9_leaves_one_complete_set_and_the_next_run_cleans(tmp_path, point, exchange,
                                                                seen):
    if exchange == "1" and resultset._EXCHANGE is None:
        pytest.skip("no renameat2 on this system")
    out = tmp_path / "run"
    write_set(out, "old")
    _kill_at(out, point, exchange)
    if seen is None:
        assert not out.exists() and len(debris(tmp_path)) >= 1
    else:
        assert tag_of(out) == seen
    # the next run: recovers the old set if the kill was between the two
    # renames, removes the debris, publishes its own set
    with ResultSet(out) as rs:
        assert tag_of(out) == (seen or "old")
        assert debris(tmp_path) == [rs.dir.name]
        (rs.dir / "results.csv").write_text("next")
        (rs.dir / "summary.json").write_text(json.dumps({"tag": "next"}))
        rs.publish(True)
    assert tag_of(out) == "next"
    assert debris(tmp_path) == []


def test_exchange_swaps_two_folders(tmp_path):
    if resultset._EXCHANGE is None:
        pytest.skip("no renameat2 on this system")
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "x").write_text("a")
    (b / "x").write_text("b")
    assert resultset.exchange(a, b)
    assert (a / "x").read_text() == "b" and (b / "x").read_text() == "a"
    with pytest.raises(OSError):
        resultset.exchange(a, tmp_path / "missing")
