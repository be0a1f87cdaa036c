#!/usr/bin/env python3
"""Build the compact marina bundle ``linegraph/sources/data/st_pere_pescador/`` from the original files.

    python scripts/convert_marina.py [--src ../shared/datasets] [--out linegraph/sources/data/st_pere_pescador]

The default ``--out`` is the package's own folder (:func:`linegraph.sources.data.marina_dir`), which
``datasets/st_pere_pescador`` links to, so the wheel ships what this writes.

``--src`` is the original distribution, outside the repository (default ``../shared/datasets``
beside it); it holds ``st_pere_pescador/`` (navigation logs, ``SOURCE.txt``) and
``st_pere_pescador_keyframe_pcd/`` (230 pcd files, ``keyFrameTimeStamps.csv``, ``SOURCE.txt``).

What it writes (the output is byte-for-byte deterministic):

* ``_040825_1735_<SENSOR>.log.gz`` -- each navigation log unchanged, gzip level 9 with no
  name or time stamp in the gzip header;
* ``keyframe_scans.npz`` -- the scans as beam/bin grid indices (see
  :mod:`linegraph.sources.datasets.marina_bundle`); refused if any point is off the
  200-beam x 0.1 m grid or does not read back exactly;
* ``SOURCE_st_pere_pescador.txt``, ``SOURCE_keyframe_pcd.txt`` -- the provenance files, verbatim;
* ``SHA256SUMS`` -- checksums of the files above (``sha256sum -c`` format);
* ``ORIGINAL_SHA256SUMS`` -- checksums of the original input files, so the bundle can be
  checked against the originals without having them: decompressing a log, or formatting a
  scan with :func:`linegraph.sources.datasets.format_pcd`, must give a file with the listed hash.

The hand-written ``README.md`` of the folder is left alone.
"""

from __future__ import annotations

import argparse
import gzip
import hashlib
import io
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # run from a checkout without installing

from linegraph.sources.data import marina_dir  # noqa: E402
from linegraph.sources.datasets import (find_log, format_keyframe_times, format_pcd, load_dgps, load_dvl,  # noqa: E402
                                load_keyframe_scans, load_mti, load_pid, load_ping_times, load_setup,
                                read_scan_bundle, write_scan_bundle)
from linegraph.sources.datasets.marina_bundle import NAV_SENSORS, SCANS_FILE  # noqa: E402

LOADERS = {"DGPS": load_dgps, "DVL": load_dvl, "MTi": load_mti, "PID": load_pid,
           "SETUP": load_setup, "IS_timestamps": load_ping_times}


def gzip_bytes(data: bytes) -> bytes:
    """Deterministic gzip: level 9, empty file name, mtime 0."""
    buf = io.BytesIO()
    with gzip.GzipFile(filename="", mode="wb", compresslevel=9, fileobj=buf, mtime=0) as gz:
        gz.write(data)
    return buf.getvalue()


def same(a, b) -> bool:
    """Equal loader results (dataclasses of arrays), NaN == NaN; ``source`` (the file each was
    read from) is not compared."""
    for key, va in vars(a).items():
        if key == "source":
            continue
        vb = getattr(b, key)
        if isinstance(va, np.ndarray):
            if not np.array_equal(va, vb, equal_nan=va.dtype.kind == "f"):
                return False
        elif va != vb:
            return False
    return True


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--src", type=Path, default=REPO.parent / "shared" / "datasets",
                    help="folder holding st_pere_pescador/ and st_pere_pescador_keyframe_pcd/")
    ap.add_argument("--out", type=Path, default=marina_dir())
    args = ap.parse_args(argv)
    nav, pcd = args.src / "st_pere_pescador", args.src / "st_pere_pescador_keyframe_pcd"
    args.out.mkdir(parents=True, exist_ok=True)
    written = []
    originals: dict[str, bytes] = {}  # name -> original bytes, for ORIGINAL_SHA256SUMS

    for sensor in NAV_SENSORS:
        src = find_log(nav, sensor)
        if src.name.endswith(".gz"):
            raise SystemExit(f"{src}: expected the uncompressed original")
        dst = args.out / (src.name + ".gz")
        dst.write_bytes(gzip_bytes(src.read_bytes()))
        load = LOADERS[sensor]
        if gzip.decompress(dst.read_bytes()) != src.read_bytes() or not same(load(src), load(dst)):
            raise SystemExit(f"{dst}: does not read back as {src}")
        written.append(dst)
        originals[src.name] = src.read_bytes()
        print(f"{dst.name:40s} {src.stat().st_size:>9d} -> {dst.stat().st_size:>8d} bytes")

    scans = load_keyframe_scans(pcd)  # refuses any point off the grid
    dst = args.out / SCANS_FILE
    summary = write_scan_bundle(scans, dst)
    back = read_scan_bundle(dst)
    exact = all(np.array_equal(getattr(back, k), getattr(scans, k)) for k in ("number", "offsets", "beam", "bin"))
    exact &= all(np.array_equal(a, b) and np.array_equal(np.signbit(a), np.signbit(b))
                 for a, b in ((back.x, scans.x), (back.y, scans.y),
                              (back.times.begin, scans.times.begin), (back.times.end, scans.times.end)))
    # Stronger than value equality: the bundle must give back the original files' bytes.
    for i, n in enumerate(back.number):
        name = f"pclKeyFrame{n}.pcd"
        originals[name] = (pcd / name).read_bytes()
        sl = back.scan(i)
        exact &= format_pcd(back.x[sl], back.y[sl]).encode("ascii") == originals[name]
    originals["keyFrameTimeStamps.csv"] = (pcd / "keyFrameTimeStamps.csv").read_bytes()
    exact &= format_keyframe_times(back.times).encode("ascii") == originals["keyFrameTimeStamps.csv"]
    if not exact:
        dst.unlink()
        raise SystemExit(f"{dst}: does not give back the original pcd/csv files exactly; removed")
    written.append(dst)
    print(f"{dst.name:40s} {summary['scans']} scans, {summary['points']} points, "
          f"fixes x/y {summary['fixes_x']}/{summary['fixes_y']} -> {dst.stat().st_size} bytes")

    for src, name in ((nav / "SOURCE.txt", "SOURCE_st_pere_pescador.txt"),
                      (pcd / "SOURCE.txt", "SOURCE_keyframe_pcd.txt")):
        (args.out / name).write_bytes(src.read_bytes())
        written.append(args.out / name)

    sums = "".join(f"{hashlib.sha256(p.read_bytes()).hexdigest()}  {p.name}\n" for p in sorted(written))
    (args.out / "SHA256SUMS").write_text(sums)
    (args.out / "ORIGINAL_SHA256SUMS").write_text(
        "".join(f"{hashlib.sha256(data).hexdigest()}  {name}\n" for name, data in sorted(originals.items())))
    total = sum(p.stat().st_size for p in written)
    print(f"total {total} bytes in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
