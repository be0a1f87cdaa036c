"""JSON output helpers: numpy scalars and arrays to plain Python, one place for all writers.

JSON has no NaN or infinity (RFC 8259): Python's ``json`` writes ``NaN`` / ``Infinity``, which
strict readers (``jq``, JavaScript, most GIS tools) refuse. A non-finite number is written as
``null`` -- a value that is not there -- so every file stays valid JSON."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from linegraph.outdir import atomic_write_text


def to_jsonable(obj: Any) -> Any:
    """Recursively turn numpy scalars/arrays (and tuples) into JSON-serialisable values, with
    ``None`` for a non-finite number (module docstring)."""
    if isinstance(obj, dict):
        return {k: to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        obj = obj.item()
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def dumps(obj: Any, indent: int | None = 2) -> str:
    """``obj`` as strict JSON text (numpy types converted, non-finite numbers as ``null``)."""
    return json.dumps(to_jsonable(obj), indent=indent, default=str, allow_nan=False)


def write_json(path: str | Path, obj: Any, indent: int = 2) -> None:
    """Write ``obj`` as JSON (atomically), converting numpy types; non-serialisable leftovers become strings."""
    atomic_write_text(path, dumps(obj, indent))
