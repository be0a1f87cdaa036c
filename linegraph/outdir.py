"""Output folders that are either whole or absent, and never lose a complete run.

A command writes its files into a hidden sibling folder and only when every file is written
swaps it into place (:func:`output_folder`), so an interrupted, killed or failed run leaves the
previous complete folder, never a mix of two runs or a stale figure from an earlier one.

**Checked before any work** (:func:`check_output_folder`, which every command that takes
``--out`` calls first): refused with a one-line :class:`~linegraph.errors.ConfigError` when a
folder on its path is a file, when it is under ``/proc`` or ``/sys`` (kernel filesystems that
hold no files), when its parent cannot be created or written (a probe folder is made there and
removed, which also catches read-only filesystems and root), when it exists and is not a
folder, or (with ``known``) when it holds files other than the command's own outputs (a user's
other files are never replaced).

**A symlink is followed**: ``--out latest`` with ``latest -> runs/7`` writes the run into
``runs/7`` (swapped there as below) and keeps the link, which then points at the new run; a
dangling link's target is created. A loop of links is refused.

**The swap** of ``out = P/N``, each arrow one atomic rename inside ``P`` followed by an fsync
of ``P`` (the files are fsynced before the first), so at every instant the previous or the new
complete run is on disk under one of these names::

    writing   P/.N.partial-PID                 the new files; a partial is never promoted
      |  every file written and fsynced
    ready     P/.N.ready-PID                   the new run, complete
      |  P/N -> P/.N.old-PID (when there is a previous run)
    aside     P/.N.old-PID + P/.N.ready-PID    both runs whole; no P/N for an instant
      |  P/.N.ready-PID -> P/N
    swapped   P/N (new) + P/.N.old-PID
      |  remove the old
    done      P/N

**Recovery**, by every :func:`output_folder` and :func:`check_output_folder` of that ``out``
(and by a failing swap itself): when ``P/N`` is missing, the newest ``.N.old-*`` is restored
(the last run that finished), else the newest ``.N.ready-*`` is promoted (a complete run with
no previous one); then every stale ``.N.partial-*``, ``.N.ready-*`` and ``.N.old-*`` is removed.

**Concurrency**: a run holds an exclusive ``flock`` on ``P/.N.lock`` from its recovery to the
end of its swap (the kernel drops it when a process dies), so two runs into one ``out`` write in
turn and ``out`` is one complete run, the last to finish. A leftover is stale when its PID is
not a live process, or when it was last touched over :data:`STALE_AFTER_S` ago (the PID may
have been reused); a live run's folders are left alone (where ``flock`` is not supported, this
test alone guards them).

**A full disk** (ENOSPC, EDQUOT) while writing is a one-line ``ConfigError`` naming the file;
the previous folder is left as it was.
"""

from __future__ import annotations

import errno
import os
import re
import shutil
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterable, Iterator, Optional

from linegraph.errors import ConfigError

try:
    import fcntl
except ImportError:  # pragma: no cover - not on POSIX: no lock, the PID test alone guards
    fcntl = None  # type: ignore[assignment]

#: a leftover folder untouched this long (s) is stale even when its PID is alive: the writing
#: phase of a run lasts seconds (the computation happens before it), so an hour-old partial is
#: a dead run whose PID the system gave to another process
STALE_AFTER_S = 3600.0

#: kernel filesystems: a path under them is never a place for results
PSEUDO_FILESYSTEMS = ("/proc", "/sys")

#: the errors of a full disk or an exhausted quota
NO_SPACE = (errno.ENOSPC, errno.EDQUOT)

#: the states of the swap's hidden folders (module docstring)
STATES = ("partial", "ready", "old")


def _foreign_entries(out: Path, known: frozenset[str]) -> list[str]:
    return sorted(p.name for p in out.iterdir() if p.name not in known)


def _resolve(out: Path) -> Path:
    """The folder ``out`` names, through every symlink; a loop of links is refused."""
    real = Path(os.path.realpath(out))
    if real.is_symlink():
        raise ConfigError(f"--out {out}: a loop of symbolic links")
    if not real.name:
        raise ConfigError(f"--out {out}: is the root folder")
    return real


def _check_path(out: Path, real: Path) -> None:
    """Refuse a path that can never hold a folder: under /proc or /sys, or below a file."""
    for pseudo in PSEUDO_FILESYSTEMS:
        if real == Path(pseudo) or Path(pseudo) in real.parents:
            raise ConfigError(f"--out {out}: is under {pseudo}, a kernel filesystem that holds no files")
    if real.exists() and not real.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a folder")
    for ancestor in real.parents:
        if ancestor.exists():
            if not ancestor.is_dir():
                raise ConfigError(f"--out {out}: {ancestor} is a file, not a folder")
            return


def _check_parent(out: Path, parent: Path) -> None:
    """Create ``parent`` and prove it writable by making and removing a probe folder in it."""
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out {out}: cannot create its parent folder {parent} ({exc.strerror or exc})") from None
    probe = parent / f".{os.getpid()}.probe-{time.monotonic_ns()}"
    try:
        probe.mkdir()
        probe.rmdir()
    except OSError as exc:
        raise ConfigError(f"--out {out}: the folder {parent} is not writable ({exc.strerror or exc})") from None


def _check_known(out: Path, real: Path, known: frozenset[str]) -> None:
    foreign = _foreign_entries(real, known) if real.is_dir() else []
    if foreign:
        shown = ", ".join(foreign[:5]) + (", ..." if len(foreign) > 5 else "")
        raise ConfigError(f"--out {out}: holds files that are not this command's outputs ({shown}); "
                          "give a new or empty folder")


def check_output_folder(out: str | Path, known: Optional[Iterable[str]] = None) -> Path:
    """Refuse an output folder that cannot be written, or (with ``known``) that holds files other
    than ``known``: a previous run's outputs, which the new run replaces (module docstring).
    A run killed mid-swap is recovered first. Returns ``out`` as a Path."""
    out = Path(out)
    real = _resolve(out)
    _check_path(out, real)
    _check_parent(out, real.parent)
    lock = _Lock(real, blocking=False)
    if lock.held:  # else another run is writing this folder and recovers it itself
        try:
            recover(real)
        finally:
            lock.release()
    if known is not None:
        _check_known(out, real, frozenset(known))
    return out


@contextmanager
def output_folder(out: str | Path, known: Iterable[str]) -> Iterator[Path]:
    """``with output_folder(out, known) as tmp:`` write into ``tmp``; on success it replaces ``out``.

    On any exception (or Ctrl-C) the partial folder is removed and ``out`` is left as it was;
    a full disk is a one-line ConfigError naming the file."""
    known = frozenset(known)
    real = _resolve(check_output_folder(out))
    lock = _Lock(real, blocking=True)
    try:
        recover(real)
        _check_known(Path(out), real, known)
        tmp = _hidden(real, "partial", os.getpid())
        try:
            tmp.mkdir()
            yield tmp
            _swap_into_place(tmp, real)
        except OSError as exc:
            if exc.errno in NO_SPACE:
                raise ConfigError(f"--out {out}: no space left on device while writing "
                                  f"{_failed_file(exc, tmp)}") from None
            raise
    finally:
        try:
            recover(real)  # a failed swap puts the previous run back; our own leftovers go
        finally:
            lock.release()


def _failed_file(exc: OSError, tmp: Path) -> str:
    """The file a write failed on: the error's own, else the newest in ``tmp`` (the one being written)."""
    if exc.filename:
        return Path(exc.filename).name
    files = [p for p in tmp.rglob("*") if p.is_file()] if tmp.is_dir() else []
    return max(files, key=lambda p: p.stat().st_mtime_ns).name if files else "its files"


def _hidden(real: Path, state: str, pid: int) -> Path:
    return real.parent / f".{real.name}.{state}-{pid}"


def _swap_into_place(tmp: Path, out: Path) -> None:
    """``tmp`` becomes ``out`` through the states of the module docstring: at every instant the
    previous or the new complete run is on disk, and no folder named ``out`` holds a mix."""
    pid = os.getpid()
    _fsync_tree(tmp)
    ready, old = _hidden(out, "ready", pid), _hidden(out, "old", pid)
    os.replace(tmp, ready)
    _fsync_dir(out.parent)
    if out.exists():
        os.replace(out, old)
        _fsync_dir(out.parent)
    os.replace(ready, out)
    _fsync_dir(out.parent)
    shutil.rmtree(old, ignore_errors=True)


def recover(out: str | Path) -> None:
    """Put the last complete run back at ``out`` if a swap was cut short, and remove stale
    leftovers (module docstring). Call it holding the folder's lock, or where no run is writing."""
    out = Path(out)
    found = {state: _leftovers(out, state) for state in STATES}
    if not out.exists() and not out.is_symlink():
        for state in ("old", "ready"):  # the last run that finished, else a complete one
            if found[state]:
                os.replace(found[state].pop(0), out)
                _fsync_dir(out.parent)
                break
    for folder in (f for state in STATES for f in found[state]):
        if _stale(folder):
            shutil.rmtree(folder, ignore_errors=True)


def _leftovers(out: Path, state: str) -> list[Path]:
    """The ``.NAME.STATE-PID`` folders beside ``out``, newest first."""
    pattern = re.compile(rf"\.{re.escape(out.name)}\.{state}-(\d+)")
    try:
        entries = [p for p in out.parent.iterdir() if pattern.fullmatch(p.name) and p.is_dir() and not p.is_symlink()]
    except OSError:
        return []
    return sorted(entries, key=_last_touched, reverse=True)


def _last_touched(folder: Path) -> float:
    """When ``folder`` was last changed or renamed (the ctime moves with a rename, the mtime does not)."""
    try:
        st = folder.stat()
    except OSError:
        return 0.0
    return max(st.st_mtime, st.st_ctime)


def _pid_of(folder: Path) -> int:
    return int(folder.name.rsplit("-", 1)[1])


def _stale(folder: Path) -> bool:
    """A leftover of a dead run: its PID is not alive, or it is older than :data:`STALE_AFTER_S`."""
    return not _alive(_pid_of(folder)) or time.time() - _last_touched(folder) > STALE_AFTER_S


def _alive(pid: int) -> bool:
    """Whether ``pid`` is another live process (our own leftovers are not being written: the
    caller holds the lock, or they are from a failed attempt of ours)."""
    if pid <= 0 or pid > 2 ** 22 or pid == os.getpid():  # 2^22: the kernel's largest pid_max
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # PermissionError: another user's live process
        return True
    return True


class _Lock:
    """An exclusive ``flock`` on ``P/.N.lock``, removed by its holder on release.

    The holder unlinks the file before unlocking, and a locker checks that the file it locked
    is still the one at the path (else it locked a removed file and retries), so a lock file is
    left only by a killed run, and the next run reuses it. ``held`` is False when another run
    holds it (``blocking=False``); where ``flock`` is not supported the lock is a no-op."""

    def __init__(self, out: Path, blocking: bool) -> None:
        self.path = out.parent / f".{out.name}.lock"
        self.fd: Optional[int] = None
        self.held = True
        if fcntl is None:
            return
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
            except BlockingIOError:
                os.close(fd)
                self.held = False
                return
            except OSError:  # a filesystem without flock: the PID test alone guards
                os.close(fd)
                return
            if self._same_file(fd):
                self.fd = fd
                return
            os.close(fd)

    def _same_file(self, fd: int) -> bool:
        try:
            return os.stat(self.path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            return False

    def release(self) -> None:
        if self.fd is None:
            return
        try:
            self.path.unlink(missing_ok=True)
        finally:
            os.close(self.fd)  # closing drops the flock
            self.fd = None


def _fsync_dir(folder: Path) -> None:
    """Make the renames in ``folder`` durable (a power cut, not only a kill, keeps a whole run)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:  # a filesystem that cannot fsync a folder: the rename is still atomic
        pass
    finally:
        os.close(fd)


def _fsync_tree(folder: Path) -> None:
    """fsync every file and folder under ``folder`` before it is marked complete."""
    for path in sorted(folder.rglob("*")):
        if path.is_file() and not path.is_symlink():
            fd = os.open(path, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        elif path.is_dir():
            _fsync_dir(path)
    _fsync_dir(folder)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename, so a
    reader (or an interrupted run) sees the old file or the new one, never a truncated one. A
    full disk is a one-line ConfigError naming the file, with the old file left as it was."""
    path = Path(path)
    tmp = path.parent / f".{path.name}.partial-{os.getpid()}"
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    except OSError as exc:
        if exc.errno in NO_SPACE:
            raise ConfigError(f"no space left on device while writing {path}") from None
        raise
    finally:
        tmp.unlink(missing_ok=True)
