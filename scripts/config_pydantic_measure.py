"""Prototype: what pydantic v2 (+ tomli-w) would do of linegraph.config's job, measured on
three real config trees (MarinaJobConfig, VehicleConfig, PhdVsKfConfig); docs/METHOD.md,
"Why config.py is not pydantic", gives the outcome.

The pydantic models are *generated* from the repo's dataclasses (same fields, hints, defaults,
parent defaults of sections, the same range checks) so that parity is measured on the real
configs; a hand port would have the same fields. The GLUE block is what a switch would add to
the repo; its lines are counted below. Run:

    pip install pydantic tomli-w       # pydantic also comes with open3d (through dash)
    linegraph marina --backend isam2 --out DIR
    python scripts/config_pydantic_measure.py DIR/config.json

Without pydantic it prints that nothing was measured and exits 0; without tomli-w it skips the
TOML-writer rows. It uses linegraph.config's private helpers (a measurement, not an API).
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import sys
import time
import typing
from pathlib import Path
from typing import Annotated, Any, Union

_T0 = time.perf_counter()
try:
    import pydantic
    from pydantic import (
        BaseModel,
        BeforeValidator,
        ConfigDict,
        Field,
        ValidationError,
        create_model,
        model_validator,
    )
except ImportError:
    print("pydantic is not installed: nothing measured (pip install pydantic tomli-w to measure)")
    sys.exit(0)
try:
    import tomli_w
except ImportError:
    tomli_w = None
_IMPORT_MS = (time.perf_counter() - _T0) * 1e3

import tomllib

from linegraph import config as lc
from linegraph.errors import ConfigError
from linegraph.limits import FieldRangeError

# =================================================================== GLUE (counted)
NONE_TEXT = "none"


def _none_text(v):
    """TOML has no null: "none" (any case) is None for an Optional field."""
    return None if isinstance(v, str) and v.lower() == NONE_TEXT else v


class Cfg(BaseModel):
    """Base of every config model: frozen (hashable), unknown keys refused, no coercion."""

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True)


def from_dict(cls, data, *, where="config"):
    return merge(cls(), data, where=where)


def merge(cfg, overrides, *, where="overrides"):
    """Overrides applied over ``cfg``'s own values (a partial section keeps its parent's
    default): pydantic builds a missing section from the section's defaults, so dump, update,
    validate. JSON mode, since strict Python mode refuses a list for a tuple."""
    data = cfg.model_dump()
    lc._deep_update(data, overrides)
    try:
        return type(cfg).model_validate_json(json.dumps(data), strict=True)
    except ValidationError as exc:
        raise ConfigError(_one_line(exc, type(cfg), where)) from None


def _one_line(exc: ValidationError, cls, where: str) -> str:
    """The first error as ``where: dotted.key: message, got VALUE`` (did-you-mean for a key)."""
    err = exc.errors(include_url=False)[0]
    path = tuple(str(p) for p in err["loc"])
    key = ".".join(path)
    if err["type"] == "extra_forbidden":
        names = list(_model_at(cls, path[:-1]).model_fields)
        close = difflib.get_close_matches(path[-1], names, n=3, cutoff=0.6)
        hint = "did you mean " + " or ".join(repr(".".join(path[:-1] + (c,))) for c in close) + "?" if close \
            else "valid keys: " + ", ".join(names)
        return f"{where}: unknown key {key!r} ({hint})"
    cause = (err.get("ctx") or {}).get("error")
    if isinstance(cause, FieldRangeError):
        return f"{where}: {'.'.join(path + (cause.field,))}{cause.detail}"
    if isinstance(cause, ValueError):
        return f"{where}: {key + ': ' if key else ''}{cause}"
    return f"{where}: {key}: {err['msg'].lower()}, got {json.dumps(err['input'])}"


def _model_at(cls, path):
    for name in path:
        cls = cls.model_fields[name].annotation
    return cls


def dump_json(cfg) -> str:
    return json.dumps(cfg.model_dump(mode="python"), indent=2) + "\n"


def dump_toml(cfg) -> str:
    return tomli_w.dumps(_nones(cfg.model_dump()))


def _nones(v):
    if isinstance(v, dict):
        return {k: _nones(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_nones(x) for x in v]
    return NONE_TEXT if v is None else v
# =================================================================== END GLUE


# ------------------------------------------------------------ models generated from the dataclasses
_MODELS: dict[type, type] = {}


def model_of(dc: type) -> type:
    """A frozen, strict, extra-forbidding model with ``dc``'s fields, defaults and checks;
    ``Field(description=...)`` from the ``#:`` comments (pydantic does not read them)."""
    if dc in _MODELS:
        return _MODELS[dc]
    hints = typing.get_type_hints(dc)
    reasons = lc._comment_reasons(dc)
    fields = {}
    for f in lc._init_fields(dc):
        tp = _hint(hints[f.name])
        default = lc._field_default(f)
        kw = {"description": reasons.get(f.name) or None}
        if dataclasses.is_dataclass(default):
            fields[f.name] = (tp, Field(default_factory=lambda d=default: _to_model(d), **kw))
        else:
            fields[f.name] = (tp, Field(default=default, **kw))

    def check(self):  # the dataclass's own __post_init__ checks, on the same values
        dc(**{k: _to_dc(getattr(self, k)) for k in type(self).model_fields})
        return self

    m = create_model(dc.__name__, __base__=Cfg, __validators__={"check": model_validator(mode="after")(check)},
                     **fields)
    _MODELS[dc] = m
    return m


def _hint(tp):
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if dataclasses.is_dataclass(tp):
        return model_of(tp)
    if origin is Union or (origin is not None and origin.__name__ == "UnionType"):
        inner = Union[tuple(_hint(a) for a in args)]  # noqa: UP007 (built from a tuple of hints)
        return Annotated[inner, BeforeValidator(_none_text)] if type(None) in args else inner
    if tp is tuple:
        return tuple[Any, ...]
    return tp


def _to_model(dc_value):
    return model_of(type(dc_value))(**{f.name: _to_model(getattr(dc_value, f.name)) if dataclasses.is_dataclass(
        getattr(dc_value, f.name)) else getattr(dc_value, f.name) for f in lc._init_fields(type(dc_value))})


def _to_dc(v):
    if isinstance(v, BaseModel):
        dc = next(d for d, m in _MODELS.items() if m is type(v))
        return dc(**{k: _to_dc(getattr(v, k)) for k in type(v).model_fields})
    return v


# ------------------------------------------------------------ measurements

def _count_glue() -> int:
    src = Path(__file__).read_text().split("# =================================================================== GLUE")[1]
    body = src.split("# =================================================================== END GLUE")[0]
    return sum(1 for line in body.splitlines()[1:] if line.strip())


def _err(fn, *a, **k):
    try:
        fn(*a, **k)
    except ConfigError as e:
        return str(e)
    return "(no error)"


def main() -> None:
    from linegraph.apps.experiments.phd_vs_kf import PhdVsKfConfig
    from linegraph.apps.jobs.marina import MarinaJobConfig
    from linegraph.sources.vehicle.config import VehicleConfig

    print(f"pydantic {pydantic.VERSION}, tomli-w {getattr(tomli_w, '__version__', 'not installed')}")
    print(f"glue lines (non-blank, docstrings included): {_count_glue()}")
    classes = (MarinaJobConfig, VehicleConfig, PhdVsKfConfig)
    for dc in classes:
        lc.describe(dc)  # reads (and caches) the '#:' reasons, which config.py pays for --help only
    t = time.perf_counter()
    for dc in classes:
        model_of(dc)
    print(f"(g) building the {len(_MODELS)} models: {(time.perf_counter() - t) * 1e3:.0f} ms "
          f"(importing pydantic and tomli-w before: {_IMPORT_MS:.0f} ms)")
    for dc in classes:
        m = model_of(dc)
        cfg_dc, cfg_m = dc(), m()
        print(f"\n== {dc.__name__}")
        # (d) same JSON text as config.py from the same settings
        print("  (d) dump_json identical to config.dump_json:", dump_json(cfg_m) == lc.dump_json(cfg_dc))
        print("      model_dump_json(indent=2)+newline identical:", cfg_m.model_dump_json(indent=2) + "\n" == lc.dump_json(cfg_dc))
        # (b) round trips
        back = m.model_validate_json(dump_json(cfg_m), strict=True)
        print("  (b) JSON round trip equal:", back == cfg_m)
        if tomli_w is None:
            print("  (b) TOML writer: tomli-w is not installed, skipped")
        if tomli_w is not None:
            text = dump_toml(cfg_m)
            print("  (b) tomli-w TOML round trip equal:", from_dict(m, tomllib.loads(text)) == cfg_m,
                  "| same text as config.dump_toml:", text == lc.dump_toml(cfg_dc))
        # (f)
        print("  (f) frozen:", _frozen(cfg_m), "hashable:", _hashable(cfg_m))
        # (c) descriptions
        n_leaf = len(lc.describe(dc))
        n_desc = _leaf_descriptions(m)
        n_dc = sum(1 for *_, reason in lc.describe(dc) if reason)
        print(f"  (c) leaves {n_leaf}; leaf reasons in config.describe: {n_dc}; "
              f"leaf model fields with Field(description): {n_desc}")
    _parity_details()


def _leaf_descriptions(m) -> int:
    n = 0
    for f in m.model_fields.values():
        if isinstance(f.annotation, type) and issubclass(f.annotation, BaseModel):
            n += _leaf_descriptions(f.annotation)
        else:
            n += bool(f.description)
    return n


def _frozen(cfg) -> bool:
    try:
        setattr(cfg, next(iter(type(cfg).model_fields)), None)
    except ValidationError:
        return True
    return False


def _hashable(cfg) -> bool:
    try:
        hash(cfg)
        return True
    except TypeError as e:
        print("      hash:", e)
        return False


def _parity_details() -> None:
    from linegraph.apps.jobs.marina import MarinaJobConfig
    m = model_of(MarinaJobConfig)
    dc = MarinaJobConfig
    print("\n== errors, config.py vs pydantic glue (MarinaJobConfig)")
    cases = [
        {"backend": {"robst": "cauchy"}},
        {"robust": "cauchy"},
        {"backend": {"association": {"alpha": True}}},
        {"backend": {"graph": {"relinearize_skip": 2.0}}},
        {"backend": {"association": {"alpha": "0.5"}}},
        {"backend": {"association": {"alpha": 1.5}}},
        {"backend": {"initial_sigma": [0.1, 0.1]}},
        {"backend": {"association": 3}},
        {"backend_name": "foo"},
    ]
    for case in cases:
        print(f"  {json.dumps(case)}")
        print(f"    config.py: {_err(lc.from_dict, dc, case, where='f.toml')}")
        print(f"    pydantic : {_err(from_dict, m, case, where='f.toml')}")
    print("\n== partial section keeps the parent's default (backend.association.max_gap = 3.0)")
    a = from_dict(m, {"backend": {"association": {"alpha": 0.95}}})
    b = m.model_validate_json(json.dumps({"backend": {"association": {"alpha": 0.95}}}), strict=True)
    print("  glue merge:", a.backend.association.max_gap, "| plain model_validate:", b.backend.association.max_gap,
          "| config.py:", lc.from_dict(dc, {"backend": {"association": {"alpha": 0.95}}}).backend.association.max_gap)
    print("\n== exact floats (b)")
    for x in (-0.0, 1e-300, 5e-324, 0.1 + 0.2, 2.0 ** 0.5, math.inf, -math.inf, 1.7976931348623157e308, math.nan):
        cfg = _F(v=x, pair=(x, -x))
        jb = _F.model_validate_json(dump_json(cfg), strict=True)
        try:
            jm = _same(cfg, _F.model_validate_json(cfg.model_dump_json(), strict=True))
        except ValidationError:
            jm = f"refused (written {cfg.model_dump_json()})"
        jc = _FC.model_validate_json(_FC(v=x, pair=(x, -x)).model_dump_json(), strict=True)
        line = (f"  {x!r:>24}: json.dumps -> model {_same(cfg, jb)}; model_dump_json -> model {jm}; "
                f"with ser_json_inf_nan='constants' {_same(cfg, jc)}")
        if tomli_w is not None:
            tb = from_dict(_F, tomllib.loads(dump_toml(cfg)))
            line += f"; tomli-w -> tomllib {_same(cfg, tb)} ({dump_toml(cfg).splitlines()[0]})"
        print(line)
    print(f"  _F(v=nan).model_dump_json() = {_F(v=math.nan).model_dump_json()}")
    print("\n== --set values through the glue (e): config.parse_set kept, then merge")
    items = ["backend.robust=none", "backend.graph.merge_wall_sigma=[0.1, 0.02]", "marina.align_window=300"]
    s = lc.parse_set(items)
    got = merge(m(), s, where="--set")
    print("  ", items, "->", got.backend.robust, got.backend.graph.merge_wall_sigma, got.marina.align_window)
    print("  --set backend.robust=none on a model: ", merge(m(), lc.parse_set(["backend.robust=none"])).backend.robust)
    # precedence: defaults <- file <- flags <- --set, combined as config.resolve does, checked once
    layers = [({"backend": {"robust": "huber", "association": {"alpha": 0.9}}}, "f.toml"),
              ({"backend_name": "batch"}, "--backend"), (lc.parse_set(["backend.robust=none"]), "--set")]
    got = merge(m(), lc._combined(o for o, _ in layers), where=", ".join(w for _, w in layers))
    ref = lc.merge_layers(model_dc(), layers)
    print("  layers file<-flag<-set:", got.backend_name, got.backend.robust, got.backend.association.alpha,
          got.backend.association.max_gap, "| config.py:", ref.backend_name, ref.backend.robust,
          ref.backend.association.alpha, ref.backend.association.max_gap)
    _docstrings()
    _construction()
    if len(sys.argv) > 1:
        _real_run(sys.argv[1])


def _construction() -> None:
    """Code that builds or copies configs directly (89 dataclasses.replace calls in linegraph/ and tests/)."""
    import numpy as np

    from linegraph.estimation.backends import AssociationConfig, GraphConfig
    A, G = model_of(AssociationConfig), model_of(GraphConfig)
    print("\n== direct construction and copies")
    copied = A().model_copy(update={"alpha": 2.0})
    print("  model_copy(update={'alpha': 2.0}) (for dataclasses.replace): no check ->", copied.alpha)
    print("  dataclasses.replace(AssociationConfig(), alpha=2.0):", _err(lambda: dataclasses.replace(AssociationConfig(), alpha=2.0)))
    for label, make in [("alpha=np.float32(0.9)", lambda: A(alpha=np.float32(0.9))),
                        ("relinearize_skip=np.int64(2)", lambda: G(relinearize_skip=np.int64(2))),
                        ("merge_wall_sigma=[0.1, 0.0] (a list)", lambda: G(merge_wall_sigma=[0.1, 0.0]))]:
        try:
            make()
            print(f"  strict model {label}: accepted")
        except ValidationError as e:
            print(f"  strict model {label}: refused ({e.errors()[0]['type']})")


def model_dc():
    from linegraph.apps.jobs.marina import MarinaJobConfig
    return MarinaJobConfig()


def _docstrings() -> None:
    """(c): pydantic reads a docstring under a field, not a ``#:`` comment above it."""
    class Comments(Cfg):
        model_config = ConfigDict(use_attribute_docstrings=True)
        #: the reason, as the repo writes it
        alpha: float = 0.99

    class Docstrings(Cfg):
        model_config = ConfigDict(use_attribute_docstrings=True)
        alpha: float = 0.99
        """the reason, as a docstring under the field"""

    print("\n== (c) use_attribute_docstrings")
    print("  '#:' comment above ->", repr(Comments.model_fields["alpha"].description))
    print("  docstring below    ->", repr(Docstrings.model_fields["alpha"].description))


def _real_run(path: str) -> None:
    """(d): a real run's config.json, rebuilt by the model from the same settings, and read back."""
    from linegraph.apps.jobs.marina import MarinaJobConfig
    m = model_of(MarinaJobConfig)
    text = Path(path).read_text()
    same_settings = from_dict(m, {"backend_name": "isam2"}, where="--backend")
    read_back = from_dict(m, json.loads(text), where=path)
    from linegraph.jsonio import (
        dumps,  # the writer of a run's files (non-finite -> null, no newline)
    )
    print(f"\n== (d) {path}")
    print("  config.py: jsonio.dumps(to_dict(cfg)) from the same settings == file:",
          dumps(lc.to_dict(lc.from_dict(MarinaJobConfig, {"backend_name": "isam2"}))) == text)
    print("  pydantic : jsonio.dumps(model.model_dump()) from the same settings == file:",
          dumps(same_settings.model_dump()) == text)
    print("  pydantic : model read from the file, jsonio.dumps(model_dump()) == file:", dumps(read_back.model_dump()) == text)
    print("  pydantic : model_dump_json(indent=2) == file:", read_back.model_dump_json(indent=2) == text)


class _F(Cfg):
    v: float = 0.0
    pair: tuple[float, float] = (0.0, 0.0)


class _FC(_F):
    model_config = ConfigDict(ser_json_inf_nan="constants")


def _same(a, b) -> bool:
    x, y = a.model_dump(), b.model_dump()
    return json.dumps(x, sort_keys=True) == json.dumps(y, sort_keys=True) and all(
        math.copysign(1, u) == math.copysign(1, w) for u, w in zip(_floats(x), _floats(y)))


def _floats(v):
    if isinstance(v, dict):
        for x in v.values():
            yield from _floats(x)
    elif isinstance(v, (list, tuple)):
        for x in v:
            yield from _floats(x)
    elif isinstance(v, float) and not math.isnan(v):
        yield v


if __name__ == "__main__":
    main()
