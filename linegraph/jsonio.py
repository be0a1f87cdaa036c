"""JSON output helpers: numpy scalars and arrays to plain Python, one place for all writers."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from linegraph.outdir import atomic_write_text


def to_jsonable(obj: Any) -> Any:
    """Recursively turn numpy scalars/arrays (and tuples) into JSON-serialisable values."""
    if isinstance(obj, dict):
        return {k: to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return obj


def write_json(path: str | Path, obj: Any, indent: int = 2) -> None:
    """Write ``obj`` as JSON (atomically), converting numpy types; non-serialisable leftovers become strings."""
    atomic_write_text(path, json.dumps(to_jsonable(obj), indent=indent, default=str))
