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


def to_jsonable(obj: Any, nonfinite: str = "null") -> Any:
    """Recursively turn numpy scalars/arrays (and tuples) into JSON-serialisable values; a
    non-finite number as ``None`` (``nonfinite="null"``, module docstring) or as the text
    ``"inf"`` / ``"-inf"`` / ``"nan"`` (``"text"``: a config that must read back the value)."""
    if isinstance(obj, dict):
        return {k: to_jsonable(v, nonfinite) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v, nonfinite) for v in obj]
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        obj = obj.item()
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist(), nonfinite)
    if isinstance(obj, float) and not math.isfinite(obj):
        return None if nonfinite == "null" else ("nan" if math.isnan(obj) else ("inf" if obj > 0 else "-inf"))
    return obj


def dumps(obj: Any, indent: int | None = 2, nonfinite: str = "null") -> str:
    """``obj`` as strict JSON text (numpy types converted, non-finite numbers as ``null`` or,
    with ``nonfinite="text"``, as text: :func:`to_jsonable`)."""
    return json.dumps(to_jsonable(obj, nonfinite), indent=indent, default=str, allow_nan=False)


def write_json(path: str | Path, obj: Any, indent: int = 2, nonfinite: str = "null") -> None:
    """Write ``obj`` as JSON (atomically), converting numpy types (``nonfinite``: see
    :func:`to_jsonable`); non-serialisable leftovers become strings."""
    atomic_write_text(path, dumps(obj, indent, nonfinite))
