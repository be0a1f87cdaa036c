"""Output folders that are either whole or absent.

A command writes its files into a hidden sibling folder (``.NAME.partial-PID``) and only when
every file is written swaps it into place (:func:`output_folder`), so an interrupted or failed
run leaves the previous complete folder, or nothing that looks complete, and never a mix of
two runs or a stale figure from an earlier one. The folder is checked before any work starts
(:func:`check_output_folder`): its parent must be writable, and an existing folder is only ever
replaced when it holds nothing but the command's own outputs (never a user's other files).
"""

from __future__ import annotations

import os
import shutil
from contextlib import contextmanager
from pathlib import Path
from typing import Iterable, Iterator, Optional

from linegraph.errors import ConfigError


def _foreign_entries(out: Path, known: frozenset[str]) -> list[str]:
    return sorted(p.name for p in out.iterdir() if p.name not in known)


def check_output_folder(out: str | Path, known: Optional[Iterable[str]] = None) -> Path:
    """Refuse an output folder that cannot be written, or (with ``known``) that holds files other
    than ``known``: a previous run's outputs, which the new run replaces. Returns it as a Path."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a folder")
    if out.is_dir() and known is not None:
        known = frozenset(known)
        foreign = _foreign_entries(out, known)
        if foreign:
            shown = ", ".join(foreign[:5]) + (", ..." if len(foreign) > 5 else "")
            raise ConfigError(f"--out {out}: holds files that are not this command's outputs ({shown}); "
                              "give a new or empty folder")
    parent = out.resolve().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out {out}: cannot create its parent folder ({exc.strerror or exc})") from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"--out {out}: the folder {parent} is not writable")
    return out


@contextmanager
def output_folder(out: str | Path, known: Iterable[str]) -> Iterator[Path]:
    """``with output_folder(out, known) as tmp:`` write into ``tmp``; on success it replaces ``out``.

    On any exception (or Ctrl-C) the partial folder is removed and ``out`` is left as it was.
    """
    out = check_output_folder(out, known)
    tmp = out.parent / f".{out.name}.partial-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        yield tmp
        _swap_into_place(tmp, out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _swap_into_place(tmp: Path, out: Path) -> None:
    """``tmp`` becomes ``out``; a previous ``out`` is moved aside first and removed after, so at
    no moment does a folder named ``out`` hold a mix of the two runs."""
    old = out.parent / f".{out.name}.old-{os.getpid()}"
    if out.exists():
        os.replace(out, old)
    os.replace(tmp, out)
    shutil.rmtree(old, ignore_errors=True)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename, so a
    reader (or an interrupted run) sees the old file or the new one, never a truncated one."""
    path = Path(path)
    tmp = path.parent / f".{path.name}.partial-{os.getpid()}"
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
