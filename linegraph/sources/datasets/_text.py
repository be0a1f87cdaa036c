"""Reading the whitespace-separated numeric logs of the marina dataset.

One reader serves every text log (DVL, MTi, DGPS, PID, SETUP, IS_timestamps and the raw
``_IS.log``) so that they all treat the format's quirks the same way:

* files may be gzip-compressed (name ends in ``.gz``); they are decoded as Latin-1 because
  the DGPS header holds a Latin-1 degree sign (any byte decodes, so this never fails);
* LF or CRLF line endings, lines starting with ``%`` are header lines, blank lines are
  skipped, fields are split on any run of tabs and/or spaces;
* every data row must have exactly the expected number of fields. The only tolerated
  exception is the *last* data row, which may be truncated (a log cut off mid-write): it is
  dropped with a :class:`MarinaFormatWarning`. Any other malformed row raises
  :class:`MarinaFormatError` naming the file and the 1-based line number;
* ``nan``/``inf`` tokens parse to floats; what they mean is decided by each loader, within
  the limits of :mod:`linegraph.limits` (checked by :func:`check_range` and
  :func:`check_gaps`, which name the file and line of the first row outside them).

Messages are one line: numbers are printed as plain decimals (never a numpy repr) and an
exception text quoted from below is folded onto one line (:func:`linegraph.errors.one_line`).
"""

from __future__ import annotations

import gzip
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np

from linegraph.errors import ConfigError, DataError, one_line

#: Rows converted to floats at once; bounds the memory of the token lists (the raw sonar
#: log has 503 fields per row).
_CHUNK_ROWS = 2000


class MarinaFormatError(DataError):
    """A marina log that cannot be read as its documented format (message names file:line)."""


class MarinaFileMissing(MarinaFormatError, FileNotFoundError):
    """A file or folder of the dataset is not there: a :class:`~linegraph.errors.DataError` like every bad input,
    and a :class:`FileNotFoundError` for callers that test for that."""


class MarinaFormatWarning(UserWarning):
    """A marina log was readable but had to be repaired (truncated last row, reordered rows)."""


@dataclass(frozen=True)
class Table:
    """Numeric rows of one log.

    Attributes:
        values: ``(n, ncols)`` float64, one row per data row in file order.
        lines: ``(n,)`` int64, the 1-based line number of each row in the file, so later
            checks can report where a problem is.
        header: the ``%`` header lines (without the ``%``), in order.
        path: the file the rows came from (for messages).
    """

    values: np.ndarray
    lines: np.ndarray
    header: tuple[str, ...]
    path: str


def read_text(path: str | os.PathLike) -> str:
    """The whole file as text: gunzipped if the name ends in ``.gz``, decoded as Latin-1."""
    p = Path(path)
    try:
        raw = gzip.decompress(p.read_bytes()) if p.name.endswith(".gz") else p.read_bytes()
    except (OSError, EOFError) as exc:  # missing file, or a corrupt/truncated gzip stream
        kind = MarinaFileMissing if isinstance(exc, FileNotFoundError) else MarinaFormatError
        raise kind(f"{p}: cannot read: {one_line(exc, 200)}") from exc
    return raw.decode("latin-1")


def _data_rows(text: str) -> Iterator[tuple[int, list[str]]]:
    """``(line_number, fields)`` for every non-blank, non-header line."""
    # str.splitlines would also split on \x1c-\x1e and \x85, which Latin-1 text may
    # contain; split on LF only and strip the CR of CRLF files ourselves.
    for number, line in enumerate(text.split("\n"), start=1):
        fields = line.split()
        if fields and not fields[0].startswith("%"):
            yield number, fields


def header_lines(text: str) -> tuple[str, ...]:
    """The ``%`` header lines of a log's text, without the ``%``."""
    out = []
    for line in text.split("\n"):
        s = line.strip()
        if s.startswith("%"):
            out.append(s[1:].strip())
    return tuple(out)


def rows_to_float(rows: Sequence[tuple[int, list[str]]], path: str) -> np.ndarray:
    """``(len(rows), n)`` floats of ``(line number, tokens)`` rows of equal length ``n``; a
    token that is not a number is a :class:`MarinaFormatError` naming its line."""
    flat = [tok for _, fields in rows for tok in fields]
    try:
        return np.array(flat, dtype=np.float64).reshape(len(rows), -1)
    except ValueError:
        pass
    # Slow path only to find where the bad token is.
    for number, fields in rows:
        for tok in fields:
            try:
                float(tok)
            except ValueError:
                raise MarinaFormatError(f"{path}:{number}: not a number: {tok!r}") from None
    raise AssertionError("unreachable")  # pragma: no cover


def read_table(path: str | os.PathLike, ncols: int, *, header_word: str | None = None,
               min_cols: int | None = None) -> Table:
    """Read a numeric log with ``ncols`` fields per row.

    Args:
        path: the log (``.gz`` allowed).
        ncols: required number of fields per row.
        header_word: if given and the file has ``%`` header lines, one of them must contain
            this word (case-insensitive). Catches passing e.g. the MTi log to the DGPS
            loader, which have the same number of columns.
        min_cols: rows with fewer fields are refused as a group with a hint; used to give a
            clearer message when a whole file has the wrong layout.

    Raises:
        MarinaFormatError: wrong field count (except a truncated last row), a non-number
            token, no data rows, or a header that does not match.
    """
    name = str(path)
    text = read_text(path)
    header = header_lines(text)
    if header_word is not None and header and not any(header_word.lower() in h.lower() for h in header):
        raise MarinaFormatError(f"{name}: header does not mention {header_word!r}; is this the right log?")
    rows = list(_data_rows(text))
    if rows and len(rows[-1][1]) != ncols:
        number, fields = rows[-1]
        if len(fields) < ncols:
            warnings.warn(f"{name}:{number}: last row has {len(fields)} of {ncols} fields "
                          "(truncated file?); dropped", MarinaFormatWarning, stacklevel=3)
            rows.pop()
    elif rows and not _parses(rows[-1][1]):
        # A row cut inside its last number ("1.2e") has the right count but no value.
        warnings.warn(f"{name}:{rows[-1][0]}: last row does not parse (truncated file?); dropped",
                      MarinaFormatWarning, stacklevel=3)
        rows.pop()
    if not rows:
        raise MarinaFormatError(f"{name}: no data rows")
    for number, fields in rows:
        if len(fields) != ncols:
            raise MarinaFormatError(f"{name}:{number}: expected {ncols} fields, found {len(fields)}")
    chunks = [rows_to_float(rows[i:i + _CHUNK_ROWS], name) for i in range(0, len(rows), _CHUNK_ROWS)]
    lines = np.fromiter((n for n, _ in rows), dtype=np.int64, count=len(rows))
    return Table(np.concatenate(chunks), lines, header, name)


def iter_table_chunks(path: str | os.PathLike, ncols: int) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Like :func:`read_table` but yields ``(values, lines)`` chunks of ``_CHUNK_ROWS`` rows.

    Used for the raw sonar log, whose float64 token lists would not fit in memory at once.
    Same rules: only the last data row may be short (dropped with a warning).
    """
    name = str(path)
    text = read_text(path)
    pending: list[tuple[int, list[str]]] = []
    for number, fields in _data_rows(text):
        if pending and len(pending[-1][1]) != ncols:
            bad_number, bad = pending[-1]
            raise MarinaFormatError(f"{name}:{bad_number}: expected {ncols} fields, found {len(bad)}")
        pending.append((number, fields))
        if len(pending) > _CHUNK_ROWS:
            head, pending = pending[:_CHUNK_ROWS], pending[_CHUNK_ROWS:]
            yield rows_to_float(head, name), np.array([n for n, _ in head], dtype=np.int64)
    if pending and (len(pending[-1][1]) != ncols or not _parses(pending[-1][1])):
        number, fields = pending[-1]
        if len(fields) > ncols:
            raise MarinaFormatError(f"{name}:{number}: expected {ncols} fields, found {len(fields)}")
        warnings.warn(f"{name}:{number}: last row is truncated; dropped", MarinaFormatWarning, stacklevel=3)
        pending.pop()
    if pending:
        yield rows_to_float(pending, name), np.array([n for n, _ in pending], dtype=np.int64)


def _parses(fields: list[str]) -> bool:
    try:
        for tok in fields:
            float(tok)
    except ValueError:
        return False
    return True


#: What to do with rows whose times are not strictly increasing.
ORDER_POLICIES = ("sort", "raise", "keep")


def order_rows(time: np.ndarray, lines: np.ndarray, path: str, policy: str) -> np.ndarray:
    """Indices that put the rows of a log in time order, following ``policy``.

    Rows with a non-finite time are dropped with a warning under ``"sort"`` and ``"keep"``
    (they cannot be placed on the clock) and refused under ``"raise"``.

    Policies:
        ``"sort"``: stable sort by time and drop exact duplicate times (keeping the first row
            in file order), warning with the counts and the first offending line.
        ``"raise"``: :class:`MarinaFormatError` at the first row whose time is not greater
            than the one before (file and line number). The default for ping tables, whose
            row order defines which ping belongs to which scan.
        ``"keep"``: file order, no check.

    Returns:
        int64 indices into the rows.
    """
    if policy not in ORDER_POLICIES:
        raise ConfigError(f"on_disorder must be one of {', '.join(ORDER_POLICIES)}, not {policy!r}")
    finite = np.isfinite(time)
    if not finite.all():
        first = int(lines[np.argmin(finite)])
        if policy == "raise":
            raise MarinaFormatError(f"{path}:{first}: time is not a finite number")
        warnings.warn(f"{path}: {int((~finite).sum())} rows with non-finite time dropped "
                      f"(first at line {first})", MarinaFormatWarning, stacklevel=3)
    idx = np.flatnonzero(finite)
    if policy == "keep":
        return idx
    t = time[idx]
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size == 0:
        return idx
    first = int(lines[idx[bad[0] + 1]])
    if policy == "raise":
        kind = "repeats" if t[bad[0] + 1] == t[bad[0]] else "goes back"
        raise MarinaFormatError(f"{path}:{first}: time {kind} ({float(t[bad[0] + 1]):.3f} s after "
                                f"{float(t[bad[0]]):.3f} s)")
    order = idx[np.argsort(t, kind="stable")]
    ts = time[order]
    keep = np.concatenate(([True], np.diff(ts) > 0))
    n_back = int((np.diff(t) < 0).sum())
    n_dup = int((~keep).sum())
    warnings.warn(f"{path}: times not increasing from line {first}: {n_back} steps back, "
                  f"{n_dup} duplicate times; sorted, duplicates dropped (first row kept)",
                  MarinaFormatWarning, stacklevel=3)
    return order[keep]


def check_range(values: np.ndarray, lines: np.ndarray, path: str, what: str, lo: float, hi: float,
                limit: str) -> None:
    """Refuse any value of ``values`` (one row per entry of ``lines``; ``(n,)`` or ``(n, k)``)
    outside ``[lo, hi]``, naming the file, the line of the first such row, the value and the
    limit (``limit``: e.g. ``"DataLimits.max_speed"``). NaN means
    "no value" and passes; ``+-inf`` does not.

    Raises:
        MarinaFormatError: a value outside the range.
    """
    v = np.asarray(values, dtype=np.float64)
    bad = ~(np.isnan(v) | ((v >= lo) & (v <= hi)))
    rows = bad.reshape(bad.shape[0], -1).any(axis=1)
    if not rows.any():
        return
    i = int(np.argmax(rows))
    value = float(v.reshape(v.shape[0], -1)[i][bad.reshape(bad.shape[0], -1)[i]][0])
    more = int(rows.sum()) - 1
    raise MarinaFormatError(f"{path}:{int(lines[i])}: {what} {value:.6g} outside [{lo:g}, {hi:g}] "
                            f"({limit})" + (f"; {more} more rows like it" if more else ""))


def check_gaps(time: np.ndarray, lines: np.ndarray, path: str, max_gap: float) -> None:
    """Refuse a pause longer than ``max_gap`` s between consecutive rows (in the given order),
    naming both lines: after sorting, one corrupt time far from the others shows as such a gap.

    Raises:
        MarinaFormatError: the first gap above ``max_gap``.
    """
    gap = np.diff(np.asarray(time, dtype=np.float64))
    bad = np.flatnonzero(gap > max_gap)
    if bad.size:
        i = int(bad[0])
        raise MarinaFormatError(f"{path}:{int(lines[i + 1])}: {float(gap[i]):.6g} s after the row at line "
                                f"{int(lines[i])}, longer than the {max_gap:g}-s limit (DataLimits.max_gap; "
                                "a corrupt time?)")
