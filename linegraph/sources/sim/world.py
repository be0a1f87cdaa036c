"""Line-world maps: a set of wall segments kept as a JSON data file.

Map file format (one format for every scenario, ``linegraph/sources/data/scenarios/*.json``)::

    {
      "name": "loop",
      "description": "free text",
      "units": "m",
      "segments": [[x0, y0, x1, y1], ...],      # wall segments in the map frame W
      "trajectory": {...}                        # optional, see linegraph.sources.sim.trajectory
    }

Coordinates are metres in the map frame. Files are data: once results are published from a
scenario it stays fixed.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from linegraph.sources.data import scenario_dir
from linegraph.errors import DataError
from linegraph.geometry import Segment


class MapFormatError(DataError):
    """A map file that does not follow the documented format."""


@dataclass
class LineMap:
    """Wall segments of a scenario: ``segments`` is an ``(N, 2, 2)`` array of endpoints."""

    name: str
    segments: np.ndarray
    description: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        seg = np.asarray(self.segments, dtype=float)
        if seg.ndim != 3 or seg.shape[1:] != (2, 2):
            raise MapFormatError(f"map {self.name!r}: segments must have shape (N, 2, 2), got {seg.shape}")
        if not np.all(np.isfinite(seg)):
            raise MapFormatError(f"map {self.name!r}: non-finite segment coordinates")
        lengths = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
        if np.any(lengths < 1e-6):
            bad = int(np.argmin(lengths))
            raise MapFormatError(f"map {self.name!r}: segment {bad} has zero length")
        self.segments = seg

    def __len__(self) -> int:
        return len(self.segments)

    def as_segments(self) -> list[Segment]:
        """The walls as canonical :class:`~linegraph.geometry.Segment` objects in W."""
        return [Segment.from_endpoints(s[0], s[1]) for s in self.segments]

    def bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, ymin, xmax, ymax)`` of all endpoints."""
        p = self.segments.reshape(-1, 2)
        return float(p[:, 0].min()), float(p[:, 1].min()), float(p[:, 0].max()), float(p[:, 1].max())

    def to_dict(self) -> dict[str, Any]:
        d = {"name": self.name, "description": self.description, "units": "m",
             "segments": self.segments.reshape(-1, 4).round(6).tolist()}
        d.update(self.extra)
        return d


def available_maps() -> list[str]:
    """Names of the maps shipped with the package."""
    return sorted(p.stem for p in scenario_dir().glob("*.json"))


def load_map(name_or_path: str | Path) -> LineMap:
    """Load a map by scenario name (shipped with the package) or from a JSON file path."""
    path = Path(name_or_path)
    if not path.suffix:
        # scenario names are spelled with '-' on the command line, files use '_'
        path = scenario_dir() / f"{str(name_or_path).replace('-', '_')}.json"
        if not path.exists():
            raise MapFormatError(f"unknown map {name_or_path!r}; available: {', '.join(available_maps())}")
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise MapFormatError(f"cannot read map file {path}: {exc}") from exc
    return map_from_dict(data, source=str(path))


def map_from_dict(data: dict[str, Any], source: str = "<dict>") -> LineMap:
    """Build a :class:`LineMap` from the parsed JSON structure."""
    if not isinstance(data, dict) or "segments" not in data:
        raise MapFormatError(f"{source}: a map needs a 'segments' list")
    seg = np.asarray(data["segments"], dtype=float)
    if seg.size == 0:
        seg = seg.reshape(0, 4)
    if seg.ndim != 2 or seg.shape[1] != 4:
        raise MapFormatError(f"{source}: each segment must be [x0, y0, x1, y1]")
    extra = {k: v for k, v in data.items() if k not in ("name", "description", "units", "segments")}
    return LineMap(str(data.get("name", Path(source).stem)), seg.reshape(-1, 2, 2), str(data.get("description", "")), extra)
