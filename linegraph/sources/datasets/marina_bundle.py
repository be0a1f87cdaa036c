"""The compact copy of the marina dataset shipped in ``linegraph/sources/data/st_pere_pescador/``
(``datasets/st_pere_pescador/`` of the source tree links to it).

Navigation logs are the original files gzip-compressed (read by the same loaders). The 230
key-frame scans are one ``keyframe_scans.npz`` holding, per point, its beam index ``k``
(uint8) and range bin ``b`` (uint16), plus per-scan offsets and the key-frame times.

Exact reconstruction. The pcd values were made (read back from the data, 0 exceptions in
1,092,294 points) as ``text = "%.4f" % float32(r_b * cos(theta_k))`` with
``r_b = linspace(0.1, 50, 500)[b - 1]`` and ``theta_k`` the raw log's angle, which is
``2*pi*k/200`` printed with 6 significant digits. The bundle stores the tables ``r_b``,
``cos(theta_k)``, ``sin(theta_k)`` (so no platform's ``cos`` is involved when reading), and
the reader recomputes the value in units of 1e-4 m, then patches any point listed in the
``fix_*`` arrays (none for this data; they make the format lossless for any input). The
result is bit-for-bit the float64 value of the decimal text, the sign of ``-0.0000``
included.

Reading checks every field before it is used (:data:`BUNDLE_FIELDS`): present, of its dtype
and shape, indices inside the grid (so no index wraps around or runs off a table), tables
equal to the generating ones, offsets, scan numbers and times in order; any failure is a
:class:`MarinaFormatError` naming the file and the field. A value changed *within* its domain
(one beam index for another) cannot be told from data; ``SHA256SUMS`` catches that, and
:func:`load_bundled` checks it before reading (:func:`verify_bundle`).
"""

from __future__ import annotations

import hashlib
import io
import math
import os
import warnings
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from linegraph.sources.data import marina_dir
from linegraph.sources.datasets._text import MarinaFileMissing, MarinaFormatError
from linegraph.errors import one_line
from linegraph.limits import LIMITS
from linegraph.sources.datasets.marina_nav import (DgpsLog, DvlLog, MtiLog, PidLog, PingTimes, SonarSetup,
                                           load_dgps, load_dvl, load_mti, load_pid, load_ping_times,
                                           load_setup)
from linegraph.sources.datasets.marina_sonar import (BIN_SIZE_M, N_BINS, PINGS_PER_SCAN, KeyframeScans,
                                             KeyframeTimes, load_keyframe_scans)

BUNDLE_FORMAT = 1
SCANS_FILE = "keyframe_scans.npz"
#: Sensor names of the navigation logs ``_040825_1735_<SENSOR>.log``.
NAV_SENSORS = ("DGPS", "DVL", "MTi", "PID", "SETUP", "IS_timestamps")
#: Environment variable that overrides the bundled data folder.
DATA_ENV = "LINEGRAPH_MARINA_DATA"


def default_bundle_dir() -> Path:
    """The bundle shipped in the package, :func:`linegraph.sources.data.marina_dir` (or ``$LINEGRAPH_MARINA_DATA``)."""
    env = os.environ.get(DATA_ENV)
    if env:
        return Path(env)
    return marina_dir()


def find_log(folder: str | os.PathLike, sensor: str) -> Path:
    """The ``*_<sensor>.log`` or ``*_<sensor>.log.gz`` in ``folder`` (case-insensitive,
    since the raw variant spells ``_MTI.log``).

    Raises:
        MarinaFileMissing: no such folder, or none, or more than one, matches (a
            :class:`FileNotFoundError` and a :class:`~linegraph.errors.DataError`).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise MarinaFileMissing(f"{folder}: no such folder")
    want = f"_{sensor.lower()}.log"
    hits = sorted(p for p in folder.iterdir()
                  if p.name.lower().endswith(want) or p.name.lower().endswith(want + ".gz"))
    if len(hits) != 1:
        raise MarinaFileMissing(f"{folder}: expected one *_{sensor}.log[.gz], found "
                                f"{', '.join(p.name for p in hits) if hits else 'none'}")
    return hits[0]


# --------------------------------------------------------------------------- scan tables


def angle_table(pings_per_scan: int = PINGS_PER_SCAN) -> np.ndarray:
    """The raw log's beam angles: ``2*pi*k/200`` rounded to 6 significant digits, rad."""
    return np.array([float("%g" % (2.0 * math.pi * k / pings_per_scan)) for k in range(pings_per_scan)])


def range_table(n_bins: int = N_BINS, bin_size: float = BIN_SIZE_M) -> np.ndarray:
    """The generating script's bin ranges ``linspace(bin_size, n_bins*bin_size, n_bins)``, m."""
    return np.linspace(bin_size, n_bins * bin_size, n_bins)


def _units(r_tab: np.ndarray, trig_tab: np.ndarray, beam: np.ndarray, bins: np.ndarray) -> np.ndarray:
    """Predicted coordinate in 1e-4 m units as float64 (keeps -0.0)."""
    v = (r_tab[bins.astype(np.int64) - 1] * trig_tab[beam.astype(np.int64)]).astype(np.float32)
    return np.rint(v.astype(np.float64) * 1e4)


def coords_to_units(values: np.ndarray) -> np.ndarray:
    """Exact 4-decimal coordinates (m) as float64 counts of 1e-4 m, sign of zero kept.

    Raises:
        MarinaFormatError: a value that is not a whole number of 1e-4 m.
    """
    u = np.rint(values * 1e4)
    if not np.array_equal(u / 1e4, values):
        i = int(np.argmax(u / 1e4 != values))
        raise MarinaFormatError(f"coordinate {values[i]!r} is not a multiple of 1e-4 m; cannot bundle")
    return np.copysign(u, values)


def write_scan_bundle(scans: KeyframeScans, path: str | os.PathLike) -> dict:
    """Write ``keyframe_scans.npz`` deterministically (fixed zip timestamps and order).

    Returns a summary dict (points, fixes needed) for the converter to print.
    """
    r_tab = range_table()
    th = angle_table()
    cos_tab = np.array([math.cos(t) for t in th])
    sin_tab = np.array([math.sin(t) for t in th])
    arrays = {
        "format": np.array(BUNDLE_FORMAT, dtype=np.int64),
        "number": scans.number.astype(np.int64),
        "offsets": scans.offsets.astype(np.int64),
        "beam": scans.beam.astype(np.uint8),
        "bin": scans.bin.astype(np.uint16),
        "range_table": r_tab,
        "angle_table": th,
        "cos_table": cos_tab,
        "sin_table": sin_tab,
        "keyframe_begin": scans.times.begin.astype(np.float64),
        "keyframe_end": scans.times.end.astype(np.float64),
    }
    summary = {"scans": len(scans), "points": int(scans.x.shape[0])}
    for axis, values, trig in (("x", scans.x, cos_tab), ("y", scans.y, sin_tab)):
        actual = coords_to_units(values)
        pred = _units(r_tab, trig, scans.beam, scans.bin)
        wrong = np.flatnonzero((pred != actual) | (np.signbit(pred) != np.signbit(actual)))
        arrays[f"fix_{axis}_index"] = wrong.astype(np.int64)
        arrays[f"fix_{axis}_units"] = actual[wrong]
        summary[f"fixes_{axis}"] = int(wrong.size)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as zf:
        for name in sorted(arrays):
            info = zipfile.ZipInfo(name + ".npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            member = io.BytesIO()
            np.lib.format.write_array(member, np.array(arrays[name], order="C"), allow_pickle=False)
            zf.writestr(info, member.getvalue(), compresslevel=9)
    Path(path).write_bytes(buf.getvalue())
    return summary


#: Every array of a format-1 bundle: dtype and shape, in sizes ``S`` (scans), ``P`` (points),
#: ``F`` (that axis's fixes) or numbers.
BUNDLE_FIELDS = {
    "format": ("int64", ()),
    "number": ("int64", ("S",)),
    "offsets": ("int64", ("S+1",)),
    "beam": ("uint8", ("P",)),
    "bin": ("uint16", ("P",)),
    "range_table": ("float64", (N_BINS,)),
    "angle_table": ("float64", (PINGS_PER_SCAN,)),
    "cos_table": ("float64", (PINGS_PER_SCAN,)),
    "sin_table": ("float64", (PINGS_PER_SCAN,)),
    "keyframe_begin": ("float64", ("S",)),
    "keyframe_end": ("float64", ("S",)),
    "fix_x_index": ("int64", ("Fx",)),
    "fix_x_units": ("float64", ("Fx",)),
    "fix_y_index": ("int64", ("Fy",)),
    "fix_y_units": ("float64", ("Fy",)),
}


def _open_bundle(path) -> dict[str, np.ndarray]:
    """Every array of the npz (no pickles), or :class:`MarinaFormatError` naming the file."""
    try:
        z = np.load(path, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):  # a bare .npy array, not an archive
            raise MarinaFormatError(f"{path}: cannot read scan bundle: not an npz archive")
        with z:
            return {k: z[k] for k in z.files}
    except MarinaFormatError:
        raise
    except Exception as exc:  # noqa: BLE001 -- parsing damaged bytes fails in many ways (zip CRC, zlib,
        # an npy header that does not parse: SyntaxError, TokenError; a shape too big to allocate): all mean
        # the same for the reader, an archive it cannot read
        raise MarinaFormatError(f"{path}: cannot read scan bundle: {type(exc).__name__}: {one_line(exc, 200)}") from exc


def _check_bundle_shapes(d: dict[str, np.ndarray], path) -> None:
    """Every field of :data:`BUNDLE_FIELDS` present with its dtype and shape (file and field named)."""
    missing = [k for k in BUNDLE_FIELDS if k not in d]
    if missing:
        raise MarinaFormatError(f"{path}: scan bundle has no field {', '.join(repr(k) for k in missing)}")
    for name, (dtype, _) in BUNDLE_FIELDS.items():
        if d[name].dtype != np.dtype(dtype):
            raise MarinaFormatError(f"{path}: scan bundle field {name!r} is {d[name].dtype}, expected {dtype}")
    if d["format"].shape != () or int(d["format"]) != BUNDLE_FORMAT:
        raise MarinaFormatError(f"{path}: scan bundle field 'format' is {_summary(d['format'])}, not format "
                                f"{BUNDLE_FORMAT}")
    sizes: dict[str, tuple[int, str]] = {}  # size name -> (size, the field that set it)
    for name, (_, shape) in BUNDLE_FIELDS.items():
        arr = d[name]
        if len(arr.shape) != len(shape):
            raise MarinaFormatError(f"{path}: scan bundle field {name!r} has shape {arr.shape}, "
                                    f"expected {len(shape)}-D")
        for got, want in zip(arr.shape, shape):
            like = ""
            if want == "S+1":
                want, like = sizes["S"][0] + 1, " (one more than the scans of 'number')"
            elif isinstance(want, str):
                want, first = sizes.setdefault(want, (got, name))
                like = f" like field {first!r}"
            if got != want:
                raise MarinaFormatError(f"{path}: scan bundle field {name!r} has shape {arr.shape}, expected "
                                        f"({want},){like}")


def _check_bundle_values(d: dict[str, np.ndarray], path) -> None:
    """Indices within the grid and the tables, tables equal to the generating ones (so no
    index wraps around and no entry moves points silently), times and scan numbers in order."""
    def refuse(name: str, what: str, bad: np.ndarray) -> None:
        if bad.any():
            i = int(np.argmax(bad))
            raise MarinaFormatError(f"{path}: scan bundle field {name!r}: {what} (entry {i} is "
                                    f"{d[name].reshape(-1)[i].item()!r}; {int(bad.sum())} such entries)")

    n_points = d["beam"].shape[0]
    refuse("number", "scan numbers must increase from 1", np.diff(d["number"], prepend=0) <= 0)
    off = d["offsets"]
    ends = np.zeros(off.shape, bool)
    ends[[0, -1]] = off[[0, -1]] != [0, n_points]
    refuse("offsets", f"offsets must rise from 0 to the {n_points} points",
           ends | (np.diff(off, prepend=0) < 0))
    refuse("beam", f"beam index beyond {PINGS_PER_SCAN - 1}", d["beam"] >= PINGS_PER_SCAN)
    refuse("bin", f"range bin outside 1..{N_BINS}", (d["bin"] < 1) | (d["bin"] > N_BINS))
    refuse("range_table", "not the bin ranges", ~(np.abs(d["range_table"] - range_table()) <= 1e-9))
    angle = angle_table()
    refuse("angle_table", "not the beam angles", ~(np.abs(d["angle_table"] - angle) <= 1e-9))
    for name, f in (("cos_table", np.cos), ("sin_table", np.sin)):
        refuse(name, "not the cosines/sines of the beam angles", ~(np.abs(d[name] - f(angle)) <= 1e-9))
    for name in ("keyframe_begin", "keyframe_end"):
        refuse(name, "not a finite time", ~np.isfinite(d[name]))
    refuse("keyframe_end", "a scan ends before its 'keyframe_begin'", d["keyframe_end"] <= d["keyframe_begin"])
    for axis in ("x", "y"):
        idx, units = d[f"fix_{axis}_index"], d[f"fix_{axis}_units"]
        refuse(f"fix_{axis}_index", f"point index outside 0..{n_points - 1}", (idx < 0) | (idx >= n_points))
        refuse(f"fix_{axis}_units", "not a whole number of 1e-4 m within the sonar's range",
               ~(np.abs(units) <= LIMITS.max_sonar_range * 1e4) | (units != np.rint(units)))


def _summary(a: np.ndarray) -> str:
    """A field's value for a message: the value if it is one, else its shape and dtype."""
    return repr(a.item()) if a.size == 1 else f"array {a.shape} of {a.dtype}"


def read_scan_bundle(path: str | os.PathLike) -> KeyframeScans:
    """Read ``keyframe_scans.npz`` back into :class:`KeyframeScans` (exact pcd values).

    Every field is checked against :data:`BUNDLE_FIELDS` and the grid before it is used
    (:func:`_check_bundle_shapes`, :func:`_check_bundle_values`).

    Raises:
        MarinaFormatError: an unreadable archive, or a field missing, of the wrong dtype or
            shape, or with a value off the grid, naming the file and the field.
    """
    d = _open_bundle(path)
    _check_bundle_shapes(d, path)
    _check_bundle_values(d, path)
    beam, bins, offsets = d["beam"], d["bin"], d["offsets"]
    coords = []
    for axis, trig in (("x", d["cos_table"]), ("y", d["sin_table"])):
        u = _units(d["range_table"], trig, beam, bins)
        u[d[f"fix_{axis}_index"]] = d[f"fix_{axis}_units"]
        coords.append(u / 1e4)
    number = d["number"]
    times = KeyframeTimes(number, d["keyframe_begin"], d["keyframe_end"])
    return KeyframeScans(number, offsets, coords[0], coords[1], beam, bins, times)


# --------------------------------------------------------------------------- whole dataset


@dataclass(frozen=True)
class MarinaDataset:
    """Everything of the marina log, as returned by :func:`load_bundled` / :func:`load_original`."""

    dvl: DvlLog
    mti: MtiLog
    dgps: DgpsLog
    pid: PidLog
    setup: SonarSetup
    pings: PingTimes
    scans: KeyframeScans


def _find_logs(folder: Path) -> dict[str, Path]:
    """Sensor -> its log file in ``folder`` (:func:`find_log` for each of :data:`NAV_SENSORS`)."""
    return {sensor: find_log(folder, sensor) for sensor in NAV_SENSORS}


def _load_nav(logs: dict[str, Path], scans: KeyframeScans, on_disorder: str) -> MarinaDataset:
    return MarinaDataset(
        dvl=load_dvl(logs["DVL"], on_disorder=on_disorder),
        mti=load_mti(logs["MTi"], on_disorder=on_disorder),
        dgps=load_dgps(logs["DGPS"], on_disorder=on_disorder),
        pid=load_pid(logs["PID"], on_disorder=on_disorder),
        setup=load_setup(logs["SETUP"]),
        pings=load_ping_times(logs["IS_timestamps"]),
        scans=scans,
    )


def load_bundled(root: str | os.PathLike | None = None, *, on_disorder: str = "sort",
                 verify_checksums: bool = True) -> MarinaDataset:
    """Load the bundled copy (default :func:`default_bundle_dir`); about a second. Its files are
    checked against ``SHA256SUMS`` first (:func:`verify_bundle`; ``verify_checksums=False``:
    a deliberately edited copy, with one warning)."""
    folder = Path(root) if root is not None else default_bundle_dir()
    if not (folder / SCANS_FILE).exists():
        raise MarinaFileMissing(f"no bundled marina data at {folder} (set ${DATA_ENV} or pass root)")
    logs = _find_logs(folder)
    verify_bundle(folder, strict=verify_checksums)
    return _load_nav(logs, read_scan_bundle(folder / SCANS_FILE), on_disorder)


def load_original(nav_dir: str | os.PathLike, pcd_dir: str | os.PathLike, *,
                  on_disorder: str = "sort") -> MarinaDataset:
    """Load the original files: ``st_pere_pescador/`` and ``st_pere_pescador_keyframe_pcd/``."""
    scans = load_keyframe_scans(pcd_dir)
    return _load_nav(_find_logs(Path(nav_dir)), scans, on_disorder)


# --------------------------------------------------------------------------- checksums

#: The checksum list of a bundle folder (``sha256sum -c`` format), written by scripts/convert_marina.py.
SUMS_FILE = "SHA256SUMS"
#: How a run takes a deliberately edited copy, for the messages.
CHECKSUM_OVERRIDE = "set marina.verify_checksums = false (--set marina.verify_checksums=false) to run on a deliberately edited copy"


class MarinaChecksumError(MarinaFormatError):
    """A bundle file that is not the one its ``SHA256SUMS`` lists (edited, damaged, stale)."""


class MarinaChecksumWarning(UserWarning):
    """A bundle whose files differ from its ``SHA256SUMS`` was loaded anyway (the override)."""


def read_sums(path: Path) -> dict[str, str]:
    """File name -> SHA256 hex digest of a ``sha256sum`` list (``<hex>  <name>``, ``*`` binary mark allowed)."""
    sums = {}
    for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        parts = line.split(None, 1)
        if not line.strip():
            continue
        if len(parts) != 2 or len(parts[0]) != 64 or any(c not in "0123456789abcdefABCDEF" for c in parts[0]):
            raise MarinaChecksumError(f"{path}:{i}: not a sha256sum line ('<64 hex digits>  <file>'): {line[:80]!r}")
        sums[parts[1].strip().lstrip("*")] = parts[0].lower()
    return sums


def bundle_mismatches(folder: Path) -> list[str]:
    """What in ``folder`` disagrees with its ``SHA256SUMS``: ``"NAME differs"`` / ``"NAME is
    missing"`` per listed file, or one item for a missing list. Hashing the 2 MB bundle takes
    about 10 ms."""
    sums_path = folder / SUMS_FILE
    if not sums_path.is_file():
        return [f"{sums_path} is missing (the bundle's checksums; scripts/convert_marina.py writes it)"]
    out = []
    for name, digest in read_sums(sums_path).items():
        f = folder / name
        if not f.is_file():
            out.append(f"{f} is listed in {SUMS_FILE} but missing")
        elif hashlib.sha256(f.read_bytes()).hexdigest() != digest:
            out.append(f"{f} differs from its SHA256 in {SUMS_FILE} (edited or damaged)")
    return out


def verify_bundle(folder: str | os.PathLike, *, strict: bool = True) -> list[str]:
    """Check every file of the bundle ``folder`` against its ``SHA256SUMS``.

    A value changed within its domain (one beam index for another, a velocity 0.1 -> 0.2 m/s)
    passes every format check; only the checksum tells the copy from the shipped log.

    Returns:
        The mismatches (:func:`bundle_mismatches`), empty for an intact bundle.

    Raises:
        MarinaChecksumError: (``strict``) the first mismatch, one line naming the file and the
            override; with ``strict=False`` one :class:`MarinaChecksumWarning` lists them instead.
    """
    bad = bundle_mismatches(Path(folder))
    if bad and strict:
        more = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
        raise MarinaChecksumError(f"{bad[0]}{more}; {CHECKSUM_OVERRIDE}")
    if bad:
        warnings.warn(f"running on a marina bundle that is not as its {SUMS_FILE} lists "
                      f"(marina.verify_checksums = false): {'; '.join(bad)}", MarinaChecksumWarning, stacklevel=3)
    return bad

