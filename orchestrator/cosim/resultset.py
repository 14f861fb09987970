"""The files of a run published as one set.

A run writes several files (CSV, summary, plots).  Written one by one into
the output folder, a kill between two of them leaves a new CSV beside an old
summary, and two runs into one folder mix.  :class:`ResultSet` writes every
file into a temporary sibling folder and publishes the folder as a whole:

``OUT/``
    Always the last *complete* set (or absent before the first one).
``.OUT.lock``
    A sibling lock file: ``fcntl.flock`` held for the whole run, so a second
    run that targets ``OUT`` is refused with :class:`ResultSetError` (the
    lock dies with its process: no stale lock after a kill).
``.OUT.tmp-<pid>-<random>/``
    The set being written (:attr:`ResultSet.dir`).
``OUT.incomplete-<timestamp>/``
    Where an incomplete set (a failed, diverged or interrupted run) is
    published: it never replaces a complete one.

Publishing a complete set:

* Linux with ``renameat2(RENAME_EXCHANGE)`` (glibc >= 2.28, through
  ctypes): ``OUT`` and the new folder are exchanged atomically; the old set,
  now in the temporary name, is removed.  At every instant ``OUT`` is the
  old or the new complete set.
* Otherwise two renames, ``OUT -> .OUT.old-<pid>`` then ``new -> OUT``:
  between them (two system calls) ``OUT`` is absent, with the old set in
  ``.OUT.old-*``; a kill in that window is repaired by the next run, which
  moves the old set back before it starts.

The next run that takes the lock also removes the debris of killed runs
(``.OUT.tmp-*``, ``.OUT.old-*``).  Only a folder that is empty or holds a
set (its ``marker`` file, ``summary.json`` by default) is replaced: a
folder of other files is refused rather than moved away.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import errno
import fcntl
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["ResultSet", "ResultSetError"]

_RENAME_EXCHANGE = 2  # linux/fs.h
_AT_FDCWD = -100

#: A hook for the tests: the name of a point (``"before-swap"``,
#: ``"between-renames"`` (two-rename publish only), ``"after-swap"``) at which
#: the process says so on stderr and sleeps, so that a test can kill it there.
PAUSE_ENV = "SHIMMY_RESULTSET_PAUSE"


class ResultSetError(Exception):
    """The output folder cannot take the set (locked by another run, not a
    result folder, ...); the message names the folder."""


def _renameat2():
    """glibc's ``renameat2`` or None (not Linux, older glibc)."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        f = libc.renameat2
    except (OSError, AttributeError):
        return None
    f.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                  ctypes.c_uint]
    f.restype = ctypes.c_int
    return f


_EXCHANGE = _renameat2()


def exchange(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """Atomically exchange the paths ``a`` and ``b`` (both must exist);
    False when the system cannot (no renameat2, a file system without
    RENAME_EXCHANGE); raises OSError for other errors."""
    if _EXCHANGE is None:
        return False
    rc = _EXCHANGE(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), os.fspath(a))


def _pause(point: str) -> None:
    if os.environ.get(PAUSE_ENV) == point:
        sys.stderr.write(f"resultset: paused at {point}\n")
        sys.stderr.flush()
        time.sleep(3600)


class ResultSet:
    """Context manager: write the files of a run into :attr:`dir`, then
    :meth:`publish` them as one set into ``out`` (see the module docstring).

    Parameters
    ----------
    out : str or path
        The output folder.
    marker : str, optional
        A file every set contains; an existing ``out`` without it (and not
        empty) is not replaced.

    Leaving the ``with`` block without :meth:`publish` (an exception, a
    Ctrl-C) removes :attr:`dir` and keeps ``out`` as it was.
    """

    def __init__(self, out: str | os.PathLike, marker: str = "summary.json"):
        self.out = Path(os.path.abspath(os.fspath(out)))
        self.marker = marker
        self.parent = self.out.parent
        name = self.out.name
        self.lock_path = self.parent / f".{name}.lock"
        self._tmp_prefix, self._old_prefix = f".{name}.tmp-", f".{name}.old-"
        self._lock = None
        self.dir: Path | None = None
        self.published: Path | None = None
        stamp = time.strftime("%Y%m%d-%H%M%S")
        self.incomplete = self.parent / f"{name}.incomplete-{stamp}-{os.getpid()}"

    def __enter__(self) -> ResultSet:
        self.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise ResultSetError(f"{self.out}: another run is writing into this folder "
                                 f"(lock {self.lock_path} held); wait for it or choose "
                                 "another --out") from None
        self._lock = fd
        try:
            self._recover()
            if self.out.exists() and not self._replaceable(self.out):
                raise ResultSetError(f"{self.out} exists and holds no result set (no "
                                     f"{self.marker}); choose another --out")
            self.dir = Path(tempfile.mkdtemp(prefix=self._tmp_prefix, dir=self.parent))
            os.chmod(self.dir, 0o777 & ~_umask())
        except BaseException:
            self._unlock()
            raise
        return self

    def __exit__(self, *exc) -> None:
        try:
            if self.dir is not None and self.dir.exists():
                shutil.rmtree(self.dir, ignore_errors=True)
        finally:
            self._unlock()

    def target(self, complete: bool) -> Path:
        """Where :meth:`publish` will put the set."""
        return self.out if complete else self.incomplete

    def final_path(self, path: str | os.PathLike, complete: bool = True) -> str:
        """The published path of a file written under :attr:`dir` (for the
        paths a summary names before :meth:`publish`)."""
        rel = Path(os.path.abspath(os.fspath(path))).relative_to(self.dir)
        return str(self.target(complete) / rel)

    def publish(self, complete: bool = True) -> Path:
        """Publish :attr:`dir`: as ``out`` when ``complete`` (the previous
        set removed after the swap), else as :attr:`incomplete` beside it.
        Returns the published folder."""
        if self.dir is None:
            raise ResultSetError("publish() outside the with block")
        _pause("before-swap")
        new, self.dir = self.dir, None
        if not complete:
            os.rename(new, self.incomplete)
            self.published = self.incomplete
            return self.incomplete
        if self.out.exists():
            if exchange(new, self.out):
                _pause("after-swap")
                shutil.rmtree(new, ignore_errors=True)
            else:
                old = self.parent / f"{self._old_prefix}{os.getpid()}"
                os.rename(self.out, old)
                _pause("between-renames")
                os.rename(new, self.out)
                _pause("after-swap")
                shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(new, self.out)
            _pause("after-swap")
        self.published = self.out
        return self.out

    # ----------------------------------------------------------- private
    def _replaceable(self, path: Path) -> bool:
        return path.is_dir() and not path.is_symlink() and (
            (path / self.marker).exists() or not any(path.iterdir()))

    def _recover(self) -> None:
        """With the lock held: undo a two-rename publish cut between its
        renames, and remove what killed runs left."""
        olds = sorted(self.parent.glob(self._old_prefix + "*"))
        if olds and not self.out.exists():
            os.rename(olds.pop(), self.out)
        for p in olds + sorted(self.parent.glob(self._tmp_prefix + "*")):
            shutil.rmtree(p, ignore_errors=True)

    def _unlock(self) -> None:
        if self._lock is not None:
            os.close(self._lock)  # releases the flock
            self._lock = None


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
