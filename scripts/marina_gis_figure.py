#!/usr/bin/env python3
"""The marina walls of a run's ``map.geojson`` over the raw DGPS track, in longitude / latitude.

    linegraph marina --backend isam2 --out runs/marina
    python scripts/marina_gis_figure.py runs/marina [--out docs/marina_geojson.png]

Both layers are drawn as they are in WGS84, with no linegraph conversion in between: the walls
are the GeoJSON file's positions (read with ``json``), the track the log's own DGPS latitudes
and longitudes (every valid fix). The axes' aspect is ``1 / cos(latitude)``, so a metre east is
as long as a metre north.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from linegraph.sources.datasets import load_bundled, valid_fixes  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="a marina run folder holding map.geojson")
    ap.add_argument("--out", type=Path, default=Path("docs/marina_geojson.png"))
    args = ap.parse_args(argv)
    walls = json.loads((args.run / "map.geojson").read_text())["features"]
    dgps = load_bundled().dgps
    ok = valid_fixes(dgps.lat_deg, dgps.lon_deg, dgps.status)
    lat, lon = np.asarray(dgps.lat_deg)[ok], np.asarray(dgps.lon_deg)[ok]
    fig, ax = plt.subplots(figsize=(8, 7))
    ax.plot(lon, lat, color="0.55", lw=0.8, label=f"DGPS track ({ok.sum()} fixes)")
    for k, f in enumerate(walls):
        xy = np.asarray(f["geometry"]["coordinates"])
        ax.plot(xy[:, 0], xy[:, 1], color="tab:red", lw=2.0, label=f"walls, map.geojson ({len(walls)})" if k == 0 else None)
    ax.set_aspect(1.0 / math.cos(math.radians(float(np.mean(lat)))))
    ax.set_xlabel("longitude [deg E, WGS84]")
    ax.set_ylabel("latitude [deg N, WGS84]")
    ax.ticklabel_format(useOffset=False, style="plain")
    ax.set_title("St. Pere Pescador: map.geojson walls over the DGPS track")
    ax.legend(loc="best")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
