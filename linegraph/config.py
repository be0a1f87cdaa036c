"""One config surface: typed dataclass configs from defaults, a file and ``--set`` overrides.

Every setting of a command is a field of a (nested, frozen) dataclass, with its default and
the reason for it in ``#:`` comment lines directly above the field (or in
``field(metadata={"help": ...})``). This module moves such configs to and from plain values:

* :func:`to_dict`, :func:`dump_json`, :func:`dump_toml`, :func:`format_value` write a config;
* :func:`from_dict` and :func:`merge` read one, strictly: an unknown key or a value of the wrong
  type is a one-line :class:`~linegraph.errors.ConfigError` naming the dotted key;
* :func:`load_config_file`, :func:`parse_set`, :func:`apply_overrides` and :func:`resolve`
  apply ``defaults <- --config FILE <- --set KEY=VALUE``, in that order;
* :func:`describe` and :func:`format_defaults` list every default with its reason.

Value rules, the same for JSON, TOML and ``--set``:

* ``None`` is JSON ``null``. TOML has no null: a key left out keeps its default, and the
  string ``"none"`` (any case) means None for an Optional field; :func:`dump_toml` writes
  None as ``"none"``. So an Optional[str] field cannot hold the text "none".
* Ints are accepted for float fields (``1`` gives ``1.0``); bools are never numbers and
  floats never ints (``2.0`` is not an int).
* Floats are written with ``repr``, so they read back bit-identical: ``-0.0`` keeps its sign,
  ``1e-300`` and subnormals (``5e-324``) are exact. Infinities are ``inf``/``-inf`` in TOML
  and the texts ``"inf"``/``"-inf"`` in JSON (strict JSON has none; a float field reads
  :data:`NONFINITE_TEXT`, and Python's ``Infinity`` too), NaN ``nan`` / ``"nan"`` (a config
  holding NaN reads back as NaN, though NaN is not ``==`` itself).
* Tuples are written as lists; ``tuple[float, float]`` needs exactly two values,
  ``tuple[int, ...]`` any number. Untyped containers (bare ``tuple``, ``dict``) keep what was
  read, so in TOML a None inside them reads back as the string "none", and in JSON an
  infinity or NaN inside them as its text.
"""

from __future__ import annotations

import ast
import dataclasses
import datetime
import difflib
import functools
import inspect
import json
import math
import numbers
import re
import textwrap
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal, NamedTuple, Union

import numpy as np

from linegraph.errors import ConfigError
from linegraph.jsonio import dumps
from linegraph.limits import FieldRangeError

try:
    import tomllib
except ImportError:  # Python 3.10: JSON config files only
    tomllib = None

#: how None is written in TOML (which has no null) and read for an Optional field
NONE_TEXT = "none"
#: the texts a float field also takes: strict JSON (what config.json is) has no infinity or NaN
NONFINITE_TEXT = ("inf", "+inf", "-inf", "infinity", "+infinity", "-infinity", "nan")
_MISSING = dataclasses.MISSING
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_TOML_AT = re.compile(r"^(.*?)\s*\(at line (\d+), column (\d+)\)$")
_ESCAPES = {'"': '\\"', "\\": "\\\\", "\n": "\\n", "\t": "\\t", "\r": "\\r"}


class _Mismatch(ConfigError):
    """A value of the wrong type: a union tries its next member on this (and only this)."""


class _Ctx(NamedTuple):
    """Where a value comes from (``where``: a file name, ``--set``) and the root config class."""

    where: str
    root: type


# ----------------------------------------------------------------------------- helpers


def _is_instance(value) -> bool:
    return dataclasses.is_dataclass(value) and not isinstance(value, type)


def _init_fields(cls) -> list[dataclasses.Field]:
    """The fields a config file can set (``init=False`` fields are computed, not set)."""
    return [f for f in dataclasses.fields(cls) if f.init]


@functools.lru_cache(maxsize=None)
def _hints(cls) -> dict[str, Any]:
    """Resolved type hints (the modules use ``from __future__ import annotations``)."""
    return typing.get_type_hints(cls)


def _has_default(f: dataclasses.Field) -> bool:
    return f.default is not _MISSING or f.default_factory is not _MISSING


def _field_default(f: dataclasses.Field):
    """The field's default value (a fresh one from its factory), or ``_MISSING``."""
    if f.default is not _MISSING:
        return f.default
    return f.default_factory() if f.default_factory is not _MISSING else _MISSING


def _default_instance(cls):
    """``cls()`` when every field has a default, else None."""
    return cls() if all(_has_default(f) for f in _init_fields(cls)) else None


def _dotted(path: tuple) -> str:
    return ".".join(path)


def _index(path: tuple, i: int) -> tuple:
    """The path of item ``i`` of the sequence at ``path``: ``a.b[i]``."""
    return path[:-1] + (f"{path[-1]}[{i}]",) if path else (f"[{i}]",)


def _show(value) -> str:
    """A bad value for an error message: one line, no numpy reprs, at most 80 characters."""
    try:
        text = format_value(value)
    except ConfigError:
        text = repr(value)
    text = text.replace("\n", "\\n")
    return text if len(text) <= 80 else text[:77] + "..."


def _type_error(tp, value, ctx: _Ctx, path: tuple) -> _Mismatch:
    return _Mismatch(f"{ctx.where}: {_dotted(path)}: expected {type_str(tp)}, got {_show(value)}")


def type_str(tp) -> str:
    """A short name of a type hint: ``float``, ``str | none``, ``tuple[float, float]``, ..."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp is type(None):
        return NONE_TEXT
    if tp is Any:
        return "any"
    if origin in (Union, types.UnionType):
        return " | ".join(type_str(a) for a in args)
    if origin is Literal:
        return "one of " + ", ".join(format_value(a) for a in args)
    if origin is not None and args:
        inner = ", ".join("..." if a is Ellipsis else type_str(a) for a in args)
        return f"{getattr(origin, '__name__', origin)}[{inner}]"
    return getattr(tp, "__name__", repr(tp))


# ----------------------------------------------------------------------------- writing


def to_dict(cfg) -> dict:
    """The config ``cfg`` (a dataclass instance, nested ones allowed) as plain values: dicts
    in field order, lists (from tuples), str, int, float, bool and None; numpy scalars become
    Python numbers."""
    if not _is_instance(cfg):
        raise ConfigError(f"to_dict: expected a dataclass instance, got {type(cfg).__name__}")
    return _plain(cfg, ())


def _plain(value, path: tuple):
    """``value`` as a plain JSON/TOML value; ``path`` names it in errors."""
    if _is_instance(value):
        return {f.name: _plain(getattr(value, f.name), path + (f.name,)) for f in _init_fields(type(value))}
    if value is None or isinstance(value, (bool, np.bool_)):
        return None if value is None else bool(value)
    if isinstance(value, numbers.Integral):  # int, np.integer
        return int(value)
    if isinstance(value, numbers.Real):  # float, np.floating
        return float(value)
    if isinstance(value, str):
        return str(value)
    if isinstance(value, np.ndarray):
        return _plain(value.tolist(), path)
    if isinstance(value, (tuple, list)):
        return [_plain(v, _index(path, i)) for i, v in enumerate(value)]
    if isinstance(value, Mapping):
        return _plain_table(value, path)
    raise ConfigError(f"{_dotted(path) or 'config'}: cannot write a {type(value).__name__} value to a config file")


def _plain_table(value: Mapping, path: tuple) -> dict:
    """A mapping with string keys as a plain dict (TOML and JSON keys are strings)."""
    out = {}
    for key, v in value.items():
        if not isinstance(key, str):
            raise ConfigError(f"{_dotted(path) or 'config'}: table keys must be strings, got {key!r}")
        out[key] = _plain(v, path + (key,))
    return out


def format_value(value) -> str:
    """``value`` as one TOML literal, which is also what ``--set KEY=VALUE`` reads:
    ``0.01``, ``[0.01, 0.02]``, ``"cauchy"``, ``true``, ``"none"`` (None), ``{alpha = 0.99}``."""
    return _toml_value(_plain(value, ()))


def _toml_value(v) -> str:
    """A plain value (see :func:`_plain`) as an inline TOML literal."""
    if v is None:
        return _toml_string(NONE_TEXT)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return _toml_string(v)
    if isinstance(v, list):
        return "[" + ", ".join(map(_toml_value, v)) + "]"
    return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"


def _toml_string(s: str) -> str:
    """A TOML basic string; control characters (and DEL, which TOML forbids raw) as ``\\uXXXX``."""
    out = []
    for ch in s:
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.fullmatch(key) else _toml_string(key)


def dump_json(cfg) -> str:
    """``cfg`` as strict JSON: field order, indent 2; floats by ``repr`` (json's own), so exact;
    an infinity or NaN as the text ``"inf"`` / ``"-inf"`` / ``"nan"``, which a float field reads."""
    return dumps(to_dict(cfg), indent=2, nonfinite="text") + "\n"


def dump_toml(cfg) -> str:
    """``cfg`` as TOML that :mod:`tomllib` reads back to the same config: the values of each
    table first, then its sections as ``[a.b]`` tables; None written as ``"none"``."""
    lines: list[str] = []
    _toml_table(to_dict(cfg), (), lines)
    return "\n".join(lines) + "\n" if lines else ""


def _toml_table(table: dict, path: tuple, lines: list[str]) -> None:
    """Append ``table`` (at ``path``): header, values, then each sub-table (TOML puts a
    table's values before any sub-table header). An empty table still gets its header."""
    values = [(k, v) for k, v in table.items() if not isinstance(v, dict)]
    subs = [(k, v) for k, v in table.items() if isinstance(v, dict)]
    if path and (values or not subs):
        if lines:
            lines.append("")
        lines.append("[" + ".".join(map(_toml_key, path)) + "]")
    lines.extend(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in values)
    for key, sub in subs:
        _toml_table(sub, path + (key,), lines)


# ----------------------------------------------------------------------------- reading


def from_dict(cls, data, *, where: str = "config"):
    """``cls`` built from ``data`` (a dict as read from a file). Missing keys keep the defaults
    (a nested section starts from its parent's default, e.g. MarinaConfig's association with
    ``max_gap=3.0``); unknown keys and badly typed values raise ConfigError naming the dotted
    key, prefixed by ``where``."""
    return _build(cls, None, data, _Ctx(where, cls), ())


def merge(cfg, overrides, *, where: str = "overrides"):
    """A copy of ``cfg`` with ``overrides`` (a nested, partial dict) applied, by
    ``dataclasses.replace`` section by section; the same checks as :func:`from_dict`."""
    if not _is_instance(cfg):
        raise ConfigError(f"merge: expected a dataclass instance, got {type(cfg).__name__}")
    return _build(type(cfg), cfg, overrides, _Ctx(where, type(cfg)), ())


def _build(cls, base, data, ctx: _Ctx, path: tuple):
    """``cls`` from ``base`` (an instance, or None: the field defaults) with ``data`` applied."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{ctx.where}: expected a table of {cls.__name__} settings, got {_show(data)}")
    fields = {f.name: f for f in _init_fields(cls)}
    hints = _hints(cls)
    values = {}
    for key, value in data.items():
        if key not in fields:
            raise ConfigError(_unknown_key(key, list(fields), ctx, path))
        current = getattr(base, key) if base is not None else _field_default(fields[key])
        values[key] = _coerce(hints[key], value, current, ctx, path + (key,))
    return _construct(cls, base, values, fields, ctx, path)


def _construct(cls, base, values: dict, fields: dict, ctx: _Ctx, path: tuple):
    """``cls(**values)`` or ``replace(base, **values)``; the class's own range checks
    (``__post_init__``) reported with the section's key, a field's range
    (:func:`linegraph.limits.check_fields`) with the field's full dotted key."""
    if base is None:
        missing = [name for name, f in fields.items() if name not in values and not _has_default(f)]
        if missing:
            raise ConfigError(f"{ctx.where}: missing key {_dotted(path + (missing[0],))!r} (it has no default)")
    try:
        return cls(**values) if base is None else dataclasses.replace(base, **values)
    except FieldRangeError as exc:  # named by its dotted key in the file: sonar.yaw_deg
        raise ConfigError(f"{ctx.where}: {_dotted(path + (exc.field,))}{exc.detail}") from exc
    except ValueError as exc:  # ConfigError is a ValueError
        raise ConfigError(f"{ctx.where}: {_dotted(path) + ': ' if path else ''}{exc}") from exc


def _unknown_key(key, names: list[str], ctx: _Ctx, path: tuple) -> str:
    """The message for an unknown key: the closest valid keys, or the valid keys here."""
    dotted = _dotted(path + (str(key),))
    close = _suggestions(str(key), path, names, _leaf_keys(ctx.root))
    if close:
        hint = "did you mean " + " or ".join(map(repr, close)) + "?"
    else:
        shown = ", ".join(names[:30]) + (", ..." if len(names) > 30 else "")
        hint = f"valid keys{' of ' + _dotted(path) if path else ''}: {shown}"
    return f"{ctx.where}: unknown key {dotted!r} ({hint})"


def _suggestions(key: str, path: tuple, names: list[str], leaves: list[str]) -> list[str]:
    """Up to three valid keys near ``key`` (at ``path``): a close name in the same section,
    or a leaf of another section with a close last name (``robust`` -> ``backend.robust``)."""
    here = [_dotted(path + (n,)) for n in difflib.get_close_matches(key, names, n=3, cutoff=0.6)]
    ratio = lambda k: difflib.SequenceMatcher(None, key, k.rsplit(".", 1)[-1]).ratio()  # noqa: E731
    moved = sorted((k for k in leaves if ratio(k) >= 0.8), key=ratio, reverse=True)
    return list(dict.fromkeys(here + moved))[:3]


def _coerce(tp, value, current, ctx: _Ctx, path: tuple):
    """``value`` read as type hint ``tp``; ``current`` is the value it replaces (the base of a
    partial section)."""
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin in (Union, types.UnionType):
        return _coerce_union(tp, value, current, ctx, path)
    if origin is Literal:
        return _coerce_literal(tp, value, ctx, path)
    if dataclasses.is_dataclass(tp):
        return _coerce_section(tp, value, current, ctx, path)
    is_table = tp is dict or origin is dict
    if isinstance(value, Mapping) and not is_table:
        raise _Mismatch(f"{ctx.where}: {_dotted(path)!r} is a value ({type_str(tp)}), not a section")
    if tp in (tuple, list) or origin in (tuple, list):
        return _coerce_sequence(tp, value, ctx, path)
    if is_table:
        return _coerce_table(tp, value, ctx, path)
    return _coerce_scalar(tp, value, ctx, path)


def _coerce_union(tp, value, current, ctx: _Ctx, path: tuple):
    """``X | None`` (None or the text "none" give None) and ``X | Y``: the first member that
    takes the value."""
    args = typing.get_args(tp)
    options = [a for a in args if a is not type(None)]
    if len(options) < len(args) and (value is None or (isinstance(value, str) and value.lower() == NONE_TEXT)):
        return None
    for option in options:
        try:
            return _coerce(option, value, current, ctx, path)
        except _Mismatch:
            pass
    raise _type_error(tp, value, ctx, path)


def _coerce_literal(tp, value, ctx: _Ctx, path: tuple):
    """One of the ``Literal`` choices (same type too: ``True`` is not ``1``)."""
    choices = typing.get_args(tp)
    for choice in choices:
        if type(choice) is type(value) and choice == value:
            return choice
    err = _type_error(tp, value, ctx, path)
    if isinstance(value, str):
        close = difflib.get_close_matches(value, [c for c in choices if isinstance(c, str)], n=1)
        if close:
            err = _Mismatch(f"{err} (did you mean {close[0]!r}?)")
    raise err


def _coerce_section(tp, value, current, ctx: _Ctx, path: tuple):
    """A nested config: an instance as is, or a table applied to ``current`` (or defaults)."""
    if isinstance(value, tp):
        return value
    if not isinstance(value, Mapping):
        first = _init_fields(tp)[0].name if _init_fields(tp) else "..."
        key = _dotted(path)
        raise _Mismatch(f"{ctx.where}: {key!r} is a section ({tp.__name__}), not a value: "
                        f"set one of its keys, e.g. {key}.{first}")
    return _build(tp, current if isinstance(current, tp) else None, value, ctx, path)


def _coerce_sequence(tp, value, ctx: _Ctx, path: tuple):
    """A list as ``tuple[X, Y]`` (that many values), ``tuple[X, ...]``, ``list[X]`` or a bare
    ``tuple``/``list`` (items kept as read)."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (list, tuple)):
        raise _type_error(tp, value, ctx, path)
    make = tuple if tp is tuple or typing.get_origin(tp) is tuple else list
    args = typing.get_args(tp)
    if not args:
        return make(value)
    if make is tuple and not (len(args) == 2 and args[1] is Ellipsis):
        if len(value) != len(args):
            raise _Mismatch(f"{ctx.where}: {_dotted(path)}: expected {len(args)} values ({type_str(tp)}), "
                            f"got {len(value)}: {_show(value)}")
        kinds = args
    else:
        kinds = (args[0],) * len(value)
    return make(_coerce(k, v, None, ctx, _index(path, i)) for i, (k, v) in enumerate(zip(kinds, value)))


def _coerce_table(tp, value, ctx: _Ctx, path: tuple) -> dict:
    """A table as a bare ``dict`` (values kept as read) or ``dict[K, V]``."""
    if not isinstance(value, Mapping):
        raise _type_error(tp, value, ctx, path)
    args = typing.get_args(tp)
    if not args:
        return dict(value)
    kt, vt = args
    return {_coerce(kt, k, None, ctx, path + (str(k),)): _coerce(vt, v, None, ctx, path + (str(k),))
            for k, v in value.items()}


def _coerce_scalar(tp, value, ctx: _Ctx, path: tuple):
    """bool, int, float (ints accepted), str; bools are not numbers. Another class takes its
    own instances only."""
    is_bool = isinstance(value, (bool, np.bool_))
    if tp is bool and is_bool:
        return bool(value)
    if tp is int and isinstance(value, numbers.Integral) and not is_bool:
        return int(value)
    if tp is float and isinstance(value, numbers.Real) and not is_bool:
        try:
            return float(value)
        except OverflowError:  # an int beyond the float range
            pass
    if tp is float and isinstance(value, str) and value.lower() in NONFINITE_TEXT:
        return float(value)  # strict JSON has no infinity: config.json writes it as text
    if tp is str and isinstance(value, str):
        return str(value)
    if not isinstance(tp, type):
        raise ConfigError(f"{ctx.where}: {_dotted(path)}: unsupported type hint {tp!r}")
    if tp not in (bool, int, float, str) and isinstance(value, tp):
        return value
    raise _type_error(tp, value, ctx, path)


# ----------------------------------------------------------------------------- files and --set


def load_config_file(path) -> dict:
    """The top-level table of a ``.json`` or ``.toml`` config file. A missing or unreadable
    file, bad syntax (with ``file:line:column``), a duplicate JSON key or a top level that is
    not a table is a one-line ConfigError."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in (".json", ".toml"):
        raise ConfigError(f"{p}: unknown config file type {p.suffix!r} (use .toml or .json)")
    text = _read_text(p)
    data = _parse_json(text, p) if suffix == ".json" else _parse_toml(text, p)
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: the top level must be a table of settings, got a {type(data).__name__}")
    return data


def _read_text(p: Path) -> str:
    """The file's UTF-8 text (a byte-order mark is dropped)."""
    try:
        return p.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise ConfigError(f"{p}: config file not found") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not UTF-8 text (byte {exc.start})") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read config file ({exc.strerror or exc})") from None


def _parse_json(text: str, p: Path):
    try:
        return json.loads(text, object_pairs_hook=_unique_keys)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{p}:{exc.lineno}:{exc.colno}: bad JSON: {exc.msg}") from None
    except ConfigError as exc:
        raise ConfigError(f"{p}: bad JSON: {exc}") from None


def _unique_keys(pairs: list) -> dict:
    """A JSON object as a dict; a repeated key is an error (json would keep the last silently)."""
    out = {}
    for key, value in pairs:
        if key in out:
            raise ConfigError(f"duplicate key {key!r}")
        out[key] = value
    return out


def _parse_toml(text: str, p: Path):
    if tomllib is None:
        raise ConfigError(f"{p}: TOML config files need Python 3.11 or later (tomllib); use a .json file")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = _TOML_AT.match(str(exc))
        at = f"{p}:{m[2]}:{m[3]}" if m else str(p)
        raise ConfigError(f"{at}: bad TOML: {m[1] if m else exc}") from None


def parse_set(items: list[str]) -> dict:
    """``["backend.robust=none", "scan.consume=3.5"]`` as a nested dict
    ``{"backend": {"robust": "none"}, "scan": {"consume": 3.5}}``. Each value is read as a TOML
    literal (``1``, ``3.5``, ``[0.01, 0.02]``, ``"a b"``, ``true``, ``{alpha = 0.95}``), else as
    a JSON one (``null``), else kept as the bare text (``cauchy``, ``none``). A later item
    replaces an earlier one of the same key."""
    out: dict = {}
    for item in items:
        parts, text = _split_set(item)
        _put(out, parts, _parse_literal(text), item)
    return out


def _split_set(item: str) -> tuple[tuple[str, ...], str]:
    """``"a.b = 1"`` -> ``(("a", "b"), "1")``."""
    if "=" not in item:
        raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. --set backend.robust=none")
    key, text = item.split("=", 1)
    parts = tuple(p.strip() for p in key.split("."))
    if not all(parts):
        raise ConfigError(f"--set {item!r}: empty name in the key {key.strip()!r}")
    if not text.strip():
        raise ConfigError(f'--set {item!r}: empty value (write none for None, "" for an empty text)')
    return parts, text.strip()


def _put(table: dict, parts: tuple, value, item: str) -> None:
    """``table[a][b]... = value``; one key cannot be both a value and a section."""
    for i, part in enumerate(parts[:-1]):
        table = table.setdefault(part, {})
        if not isinstance(table, dict):
            raise ConfigError(f"--set {item!r}: {_dotted(parts[:i + 1])!r} was already set to a value")
    old = table.get(parts[-1])
    if isinstance(old, dict) and not isinstance(value, dict):
        raise ConfigError(f"--set {item!r}: {_dotted(parts)!r} was already given keys of its own")
    if isinstance(old, dict):
        for key, v in value.items():
            _put(old, (key,), v, item)
    else:
        table[parts[-1]] = value


def _parse_literal(text: str):
    """A ``--set`` value: TOML literal, else JSON literal, else the text (dates stay text)."""
    if tomllib is not None:
        try:
            parsed = tomllib.loads(f"v = {text}")
        except tomllib.TOMLDecodeError:
            pass
        else:
            if list(parsed) == ["v"] and not isinstance(parsed["v"], (datetime.date, datetime.time)):
                return parsed["v"]
    try:
        return json.loads(text)
    except ValueError:
        return text


def apply_overrides(cfg, items: list[str]):
    """``cfg`` with ``--set`` items applied (:func:`parse_set`, then :func:`merge`)."""
    return merge(cfg, parse_set(items), where="--set") if items else cfg


def add_config_arguments(parser):
    """Add ``--config FILE`` and repeatable ``--set KEY=VALUE`` to an argparse parser (read
    them back with :func:`resolve`). For a :func:`format_defaults` epilog, make the parser
    with ``formatter_class=argparse.RawDescriptionHelpFormatter`` so its lines are kept."""
    parser.add_argument("--config", metavar="FILE", default=None,
                        help="settings file (.toml or .json) with any of the keys listed below; "
                             "applied over the defaults, before --set")
    parser.add_argument("--set", metavar="KEY=VALUE", action="append", default=None, dest="set",
                        help="override one setting, e.g. --set backend.robust=none (repeatable)")
    return parser


def resolve(cls, args, base=None, flags=()):
    """The config of one command: ``base`` (default ``cls()``) <- the ``--config`` file <- the
    named ``flags`` (``(overrides dict, where)`` pairs, e.g. ``--seed``) <- the ``--set`` items of
    the parsed ``args``, in that order (:func:`merge_layers`)."""
    cfg = cls() if base is None else base
    if not isinstance(cfg, cls):
        raise TypeError(f"resolve: base is a {type(cfg).__name__}, not a {cls.__name__}")
    layers = []
    path = getattr(args, "config", None)
    if path:
        layers.append((load_config_file(path), str(path)))
    layers.extend(flags)
    items = getattr(args, "set", None) or []
    if items:
        layers.append((parse_set(items), "--set"))
    return merge_layers(cfg, layers)


def merge_layers(cfg, layers):
    """``cfg`` with every ``(overrides, where)`` layer applied, a later layer's key winning over an
    earlier one's. They are applied in one :func:`merge`, so the config's own checks see only the
    final settings: ``observation_model = "single"`` passes once ``backend_name = "ekf"`` is in,
    whichever layer set either. An error is named after the first layer without which it goes."""
    combined = _combined(overrides for overrides, _ in layers)
    result, error = _try_merge(cfg, combined)
    if error is None:
        return result
    for i, (_, where) in enumerate(layers):
        others = _combined(o for j, (o, _) in enumerate(layers) if j != i)
        if len(layers) == 1 or _try_merge(cfg, others)[1] != error:
            merge(cfg, combined, where=where)  # raises the error, named after its layer
    return merge(cfg, combined, where=", ".join(where for _, where in layers))


def _try_merge(cfg, overrides):
    """``(merge(cfg, overrides), None)``, or ``(None, message)`` of the ConfigError it raises."""
    try:
        return merge(cfg, overrides, where=""), None
    except ConfigError as exc:
        return None, str(exc)


def _combined(layers) -> dict:
    """The nested override dicts merged into one, key by key, a later one winning."""
    out: dict = {}
    for overrides in layers:
        _deep_update(out, overrides)
    return out


def _deep_update(table: dict, overrides) -> None:
    """``table`` updated in place with a copy of ``overrides``, sections merged key by key."""
    for key, value in overrides.items():
        if isinstance(value, Mapping):
            if not isinstance(table.get(key), dict):
                table[key] = {}
            _deep_update(table[key], value)
        else:
            table[key] = value


# ----------------------------------------------------------------------------- describing


def _walk(cls, instance, prefix: str):
    """Every leaf of ``cls``: ``(dotted key, hint, default, field, owner class)``. Sections
    (fields whose hint is a dataclass) are expanded, their defaults read from ``instance``
    (the parent's default) when there is one."""
    hints = _hints(cls)
    for f in _init_fields(cls):
        default = getattr(instance, f.name) if instance is not None else _field_default(f)
        hint = hints[f.name]
        if dataclasses.is_dataclass(hint):
            sub = default if isinstance(default, hint) else _default_instance(hint)
            yield from _walk(hint, sub, f"{prefix}{f.name}.")
        else:
            yield prefix + f.name, hint, default, f, cls


@functools.lru_cache(maxsize=None)
def _leaf_keys(cls) -> list[str]:
    return [key for key, *_ in _walk(cls, None, "")]


def describe(cls, prefix: str = "") -> list[tuple[str, str, str, str]]:
    """``(key, type, default, reason)`` for every leaf of config class ``cls``: the dotted key
    (after ``prefix``, a section name), :func:`type_str`, :func:`format_value` of the default
    (``"(required)"`` if none) and the reason: ``field(metadata={"help": ...})`` or the ``#:``
    comment lines directly above the field in the class source ("" if neither)."""
    if prefix and not prefix.endswith("."):
        prefix += "."
    rows = []
    for key, hint, default, f, owner in _walk(cls, _default_instance(cls), prefix):
        shown = "(required)" if default is _MISSING else format_value(default)
        reason = f.metadata.get("help") or _comment_reasons(owner).get(f.name, "")
        rows.append((key, type_str(hint), shown, " ".join(str(reason).split())))
    return rows


@functools.lru_cache(maxsize=None)
def _comment_reasons(cls) -> dict[str, str]:
    """``{field: text}`` of the ``#:`` lines right above each field in the source of ``cls``
    and of its dataclass bases (a subclass's comment wins)."""
    out: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if dataclasses.is_dataclass(klass):
            out.update(_class_comments(klass))
    return out


def _class_comments(cls) -> dict[str, str]:
    """The ``#:`` comments above the annotated fields of one class body (ast gives the lines,
    so a docstring line that looks like ``name: ...`` is not taken for a field)."""
    try:
        lines, _ = inspect.getsourcelines(cls)
        source = textwrap.dedent("".join(lines))
        tree = ast.parse(source)
    except (OSError, TypeError, SyntaxError):  # no source (a REPL, a frozen app)
        return {}
    body = next((n for n in tree.body if isinstance(n, ast.ClassDef)), None)
    src = source.splitlines()
    out = {}
    for stmt in body.body if body else []:
        if isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name):
            out[stmt.target.id] = _comment_above(src, stmt.lineno - 1)
    return out


def _comment_above(src: list[str], i: int) -> str:
    """The ``#:`` lines directly above line ``i``, joined."""
    block = []
    j = i - 1
    while j >= 0 and src[j].strip().startswith("#:"):
        block.append(src[j].strip()[2:].strip())
        j -= 1
    return " ".join(reversed(block))


DEFAULTS_TITLE = "every default (a --config FILE.toml takes these lines; --set KEY=VALUE one of them):"


def format_defaults(cls, prefix: str = "", *, width: int = 100, title: str = DEFAULTS_TITLE) -> str:
    """Every default of ``cls`` for an argparse epilog: the title, then per leaf its reason as
    wrapped ``#`` lines and ``key = default  # type``, keys aligned. Below the title the text
    is valid TOML that reads back to the defaults (a required field is commented out)."""
    rows = describe(cls, prefix)
    kw = min(max((len(r[0]) for r in rows), default=0), 40)
    dw = min(max((len(r[2]) for r in rows), default=0), 24)
    lines = [title]
    for key, kind, default, reason in rows:
        if reason:
            lines.extend(textwrap.wrap(reason, width, initial_indent="  # ", subsequent_indent="  # ",
                                       break_long_words=False, break_on_hyphens=False))
        entry = f"{key:<{kw}} = {default:<{dw}}  # {kind}"
        lines.append(("  # " if default == "(required)" else "  ") + entry)
    return "\n".join(lines)
