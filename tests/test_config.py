"""linegraph.config: exact round trips (JSON, TOML, --set) of every config class in the repo and
of random config trees; strict, one-line errors; defaults listed with their reasons."""

from __future__ import annotations

import argparse
import dataclasses
import functools
import importlib
import json
import math
import pkgutil
import textwrap
import tomllib
from dataclasses import dataclass, field
from typing import Literal, Optional

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import linegraph
from linegraph.estimation.backends import BackendConfig, GraphConfig
from linegraph.config import (
    add_config_arguments, apply_overrides, describe, dump_json, dump_toml, format_defaults,
    format_value, from_dict, load_config_file, merge, parse_set, resolve, to_dict,
)
from linegraph.errors import ConfigError
from linegraph.frontend.msis_hough import MsisHoughParams


# ----------------------------------------------------------------------------- a test config tree


@dataclass(frozen=True)
class Leaf:
    x: float = 1.0
    n: int = 2
    flag: bool = False
    name: str = "a"


@dataclass(frozen=True)
class Mid:
    """A docstring line that looks like a field:

    pair: not a reason
    """

    leaf: Leaf = field(default_factory=Leaf)
    pair: tuple[float, float] = (0.0, 1.0)
    ints: tuple[int, ...] = ()
    maybe: Optional[float] = None
    maybe_s: str | None = "x"
    mode: Literal["fast", "exact"] = "fast"


@dataclass(frozen=True)
class Root:
    # the parent's default of a section differs from the section's own defaults
    mid: Mid = field(default_factory=lambda: Mid(pair=(2.0, 3.0)))
    opt_leaf: Optional[Leaf] = None
    table: dict = field(default_factory=dict)
    lags: tuple = (0.0, 0.5)
    scale: float = 0.5
    # a plain comment is not a reason
    #: first line of the reason
    #: and its second line
    commented: int = 3
    helped: float = field(default=0.1, metadata={"help": "from the metadata"})


@dataclass(frozen=True)
class Command:
    """A command's config made of repo sections, as the CLI will have them."""

    backend: BackendConfig = field(default_factory=BackendConfig)
    graph: GraphConfig = field(default_factory=GraphConfig)
    scan: MsisHoughParams = field(default_factory=MsisHoughParams)


@dataclass(frozen=True)
class Checked:
    positive: float = 1.0

    def __post_init__(self):
        if self.positive <= 0:
            raise ConfigError(f"positive must be > 0, got {self.positive}")


@dataclass(frozen=True)
class Outer:
    checked: Checked = field(default_factory=Checked)


def _has_nan(v) -> bool:
    if isinstance(v, float):
        return math.isnan(v)
    if isinstance(v, dict):
        return any(_has_nan(x) for x in v.values())
    return isinstance(v, list) and any(_has_nan(x) for x in v)


def _assert_same(back, cfg):
    """Same type and bit-identical values: the JSON text tells -0.0 from 0.0 and 1 from 1.0, and
    shows NaN (keys sorted: TOML writes a table's values before its sub-tables)."""
    assert type(back) is type(cfg)
    assert json.dumps(to_dict(back), sort_keys=True) == json.dumps(to_dict(cfg), sort_keys=True)
    if not _has_nan(to_dict(cfg)):
        assert back == cfg


def _set_items(cfg) -> list[str]:
    """One ``--set key=value`` per leaf, holding the value of ``cfg``."""
    return [f"{key}={format_value(functools.reduce(getattr, key.split('.'), cfg))}" for key, *_ in describe(type(cfg))]


def _from_listing(cls):
    """The config read back from :func:`format_defaults` (the lines below the title are TOML)."""
    body = format_defaults(cls).split("\n", 1)[1]
    return from_dict(cls, tomllib.loads(textwrap.dedent(body)))


# ----------------------------------------------------------------------------- every config in the repo

EXPECTED = {"AssociationConfig", "BackendConfig", "GraphConfig", "KFMapperConfig", "PHDConfig", "PTUConfig",
            "LineSensorConfig", "NavConfig", "ScanConfig", "MsisHoughParams", "MarinaConfig", "MarinaJobConfig", "SimulateConfig",
            "FilterConfig", "ExperimentConfig"}


def _repo_configs() -> list[type]:
    """Every frozen dataclass of linegraph whose fields all have defaults: the config classes."""
    found = {}
    for info in pkgutil.walk_packages(linegraph.__path__, "linegraph."):
        if info.name.endswith("__main__") or info.name == "linegraph.apps.cli":
            continue
        module = importlib.import_module(info.name)
        for obj in vars(module).values():
            if (isinstance(obj, type) and dataclasses.is_dataclass(obj) and obj.__module__ == info.name
                    and obj.__dataclass_params__.frozen
                    and all(f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
                            for f in dataclasses.fields(obj) if f.init)):
                found[f"{obj.__module__}.{obj.__qualname__}"] = obj
    return list(found.values())


def test_every_repo_config_round_trips_its_defaults():
    classes = _repo_configs()
    assert EXPECTED <= {c.__name__ for c in classes}
    for cls in classes:
        cfg = cls()
        _assert_same(from_dict(cls, json.loads(dump_json(cfg))), cfg)
        _assert_same(from_dict(cls, tomllib.loads(dump_toml(cfg))), cfg)
        _assert_same(apply_overrides(cls(), _set_items(cfg)), cfg)
        _assert_same(_from_listing(cls), cfg)
        assert describe(cls), cls


def test_repo_configs_keep_their_nested_defaults_and_reasons():
    from linegraph.apps.jobs.marina import MarinaJobConfig

    rows = {key: (kind, default, reason) for key, kind, default, reason in describe(MarinaJobConfig)}
    # the marina's association is AssociationConfig(alpha=0.99, max_gap=3.0), not the class default 1.0
    assert rows["backend.association.max_gap"][1] == "3.0"
    assert rows["marina.scan.lines.consume"][0] == "float | none"
    assert rows["marina.scan.lines.consume"][2].startswith("half-width (m) of the band of points each line removes")
    assert "parallel twin line" in rows["marina.scan.lines.consume"][2]  # the four #: lines joined
    assert rows["backend.robust"][:2] == ("str | none", '"cauchy"')
    assert rows["backend.robust"][2].startswith('"huber", "cauchy" or None: robust kernel on line observations')
    back = from_dict(MarinaJobConfig, {"backend": {"association": {"alpha": 0.95}}})
    assert back.backend.association.alpha == 0.95 and back.backend.association.max_gap == 3.0
    b = describe(BackendConfig, prefix="backend")
    assert b[0][:3] == ("backend.initial_sigma", "tuple[float, float, float]", "[0.01, 0.01, 0.01]")


def test_the_issue_examples_of_set():
    base = Command(backend=BackendConfig(robust="huber"))
    cfg = apply_overrides(base, ["graph.relinearize_skip=1", "scan.consume=3.5", "backend.robust=none",
                                 "backend.initial_sigma=[0.01,0.01,0.02]"])
    assert cfg.graph.relinearize_skip == 1 and cfg.scan.consume == 3.5 and cfg.backend.robust is None
    assert cfg.backend.initial_sigma == (0.01, 0.01, 0.02) and isinstance(cfg.backend.initial_sigma, tuple)
    assert cfg.graph.batch_every == GraphConfig().batch_every  # untouched keys keep their values
    assert apply_overrides(base, ["scan.consume=none"]).scan.consume is None


# ----------------------------------------------------------------------------- properties

floats = st.floats()  # NaN, infinities, -0.0, 1e-300 and subnormals included
ints64 = st.integers(-2 ** 63, 2 ** 63 - 1)  # TOML's integer range
texts = st.text(st.characters(codec="utf-8"), max_size=12)
leaves = st.builds(Leaf, x=floats, n=ints64, flag=st.booleans(), name=texts)
mids = st.builds(Mid, leaf=leaves, pair=st.tuples(floats, floats), ints=st.lists(ints64, max_size=4).map(tuple),
                 maybe=st.none() | floats, maybe_s=st.none() | texts.filter(lambda s: s.lower() != "none"),
                 mode=st.sampled_from(["fast", "exact"]))

def _plain(numbers):
    return st.recursive(st.booleans() | ints64 | numbers | texts,
                        lambda inner: st.lists(inner, max_size=3) | st.dictionaries(texts, inner, max_size=3),
                        max_leaves=8)


def _roots(table_numbers, lag_numbers):
    """Roots whose untyped containers (``table``, the bare tuple ``lags``) hold these numbers."""
    return st.builds(Root, mid=mids, opt_leaf=st.none() | leaves,
                     table=st.dictionaries(texts, _plain(table_numbers), max_size=3),
                     lags=st.lists(lag_numbers, max_size=4).map(tuple), scale=floats, commented=ints64,
                     helped=floats)


roots = _roots(st.floats(allow_nan=False), floats)
#: for JSON: an untyped container keeps what it reads, so an infinity in one (strict JSON's
#: text "inf") reads back as that text; typed float fields (every real config's) read the number
finite = st.floats(allow_nan=False, allow_infinity=False)
json_roots = _roots(finite, finite)
SETTINGS = settings(max_examples=100, deadline=None)


@SETTINGS
@given(json_roots)
def test_json_round_trip_is_exact(cfg):
    _assert_same(from_dict(Root, json.loads(dump_json(cfg))), cfg)


@SETTINGS
@given(roots)
def test_toml_round_trip_is_exact(cfg):
    _assert_same(from_dict(Root, tomllib.loads(dump_toml(cfg))), cfg)


@SETTINGS
@given(roots)
def test_set_of_every_leaf_round_trips(cfg):
    _assert_same(apply_overrides(Root(), _set_items(cfg)), cfg)


@SETTINGS
@given(roots, roots)
def test_merge_of_a_whole_dict_replaces_everything(a, b):
    _assert_same(merge(a, to_dict(b)), b)
    _assert_same(merge(a, {}), a)


@SETTINGS
@given(st.none() | floats)
def test_partial_dict_keeps_the_parents_defaults(x):
    cfg = from_dict(Root, {"mid": {"maybe": x}})
    assert cfg.mid.pair == (2.0, 3.0) and cfg.mid.leaf == Leaf() and cfg.scale == 0.5
    assert repr(cfg.mid.maybe) == repr(x)


# ----------------------------------------------------------------------------- value rules


def test_numbers_bools_and_none():
    cfg = from_dict(Leaf, {"x": 3})
    assert cfg.x == 3.0 and type(cfg.x) is float
    assert type(from_dict(Leaf, {"x": np.int64(2)}).x) is float
    for data in ({"x": True}, {"n": False}, {"n": 2.0}, {"n": "2"}, {"flag": 1}, {"name": 1}, {"x": 10 ** 400}):
        with pytest.raises(ConfigError):
            from_dict(Leaf, data)
    for none in (None, "none", "None", "NONE"):
        assert from_dict(Mid, {"maybe": none, "maybe_s": none}) == Mid(maybe=None, maybe_s=None)
    assert from_dict(Leaf, {"name": "none"}).name == "none"  # not Optional: just text
    assert dump_toml(Mid()).count('maybe = "none"') == 1
    assert json.loads(dump_json(Mid()))["maybe"] is None


def test_floats_are_exact():
    for x in (-0.0, 1e-300, 5e-324, 0.1, 1 / 3, 1e16, -np.inf, np.inf):
        for text, read in ((dump_json(Leaf(x=x)), json.loads), (dump_toml(Leaf(x=x)), tomllib.loads)):
            back = from_dict(Leaf, read(text)).x
            assert back == x and math.copysign(1, back) == math.copysign(1, x), (x, text)
    assert math.isnan(from_dict(Leaf, tomllib.loads(dump_toml(Leaf(x=np.nan)))).x)
    assert math.isnan(from_dict(Leaf, json.loads(dump_json(Leaf(x=np.nan)))).x)
    # strict JSON: the texts, never Python's NaN / Infinity; those still read (an older config.json)
    assert '"nan"' in dump_json(Leaf(x=np.nan)) and '"-inf"' in dump_json(Leaf(x=-np.inf))
    assert from_dict(Leaf, json.loads('{"x": Infinity}')).x == np.inf
    for text in ("inf", "-Infinity", "+inf", "NaN"):
        assert not math.isfinite(from_dict(Leaf, {"x": text}).x)
    with pytest.raises(ConfigError):
        from_dict(Leaf, {"x": "infinite"})


def test_to_dict_gives_plain_python_values():
    d = to_dict(Root(lags=(np.float64(0.25), np.int32(3)), table={"a": (np.bool_(True), np.arange(2))}))
    assert d["lags"] == [0.25, 3] and type(d["lags"][0]) is float and type(d["lags"][1]) is int
    assert d["table"] == {"a": [True, [0, 1]]} and type(d["table"]["a"][0]) is bool
    assert d["opt_leaf"] is None and d["mid"]["pair"] == [2.0, 3.0]
    with pytest.raises(ConfigError, match=r"^table.f: cannot write a builtin_function_or_method value to a config"):
        to_dict(Root(table={"f": len}))
    with pytest.raises(ConfigError, match="keys must be strings"):
        to_dict(Root(table={1: 2}))


def test_dump_formats():
    text = dump_json(Root())
    assert list(json.loads(text)) == [f.name for f in dataclasses.fields(Root)]  # field order, not sorted
    assert text.startswith('{\n  "mid": {\n    "leaf": {')
    toml = dump_toml(Root(table={"a b": {"c": [1, {"d": "q\"\n\x7f"}]}}))
    assert '[table."a b"]' in toml and tomllib.loads(toml)["table"]["a b"]["c"][1]["d"] == "q\"\n\x7f"
    assert "[table]" not in dump_toml(Root(table={"x": {}})) and "[table.x]" in dump_toml(Root(table={"x": {}}))


def test_post_init_checks_are_reported_with_their_section():
    with pytest.raises(ConfigError, match=r"^--set: checked: positive must be > 0, got -1.0$"):
        apply_overrides(Outer(), ["checked.positive=-1"])
    from linegraph.attention.ptu import PTUConfig

    with pytest.raises(ConfigError, match=r"^ptu.toml: PTUConfig: resolution and rates must be > 0$"):
        from_dict(PTUConfig, {"resolution": -1}, where="ptu.toml")


# ----------------------------------------------------------------------------- error messages


def _error(fn, *args, **kwargs) -> str:
    with pytest.raises(ConfigError) as e:
        fn(*args, **kwargs)
    msg = str(e.value)
    assert "\n" not in msg and "np." not in msg and "Traceback" not in msg
    return msg


def test_unknown_keys_name_the_dotted_key_and_suggest():
    assert _error(from_dict, Root, {"mid": {"leaf": {"nmae": "b"}}}) == \
        "config: unknown key 'mid.leaf.nmae' (did you mean 'mid.leaf.name'?)"
    assert _error(from_dict, Root, {"sacle": 1}, where="run.toml") == \
        "run.toml: unknown key 'sacle' (did you mean 'scale' or 'table'?)"
    # the right name in another section
    assert "did you mean 'mid.maybe_s'" in _error(from_dict, Root, {"maybe_s": "y"})
    assert _error(from_dict, Root, {"mid": {"zzz": 1}}) == \
        "config: unknown key 'mid.zzz' (valid keys of mid: leaf, pair, ints, maybe, maybe_s, mode)"


def test_type_errors_name_key_type_and_value():
    assert _error(from_dict, Root, {"mid": {"maybe": "abc"}}) == "config: mid.maybe: expected float | none, got \"abc\""
    assert _error(from_dict, Root, {"mid": {"leaf": {"n": np.float64(2.5)}}}) == \
        "config: mid.leaf.n: expected int, got 2.5"
    assert _error(from_dict, Root, {"mid": {"pair": [1.0]}}) == \
        "config: mid.pair: expected 2 values (tuple[float, float]), got 1: [1.0]"
    assert _error(from_dict, Root, {"mid": {"ints": [1, 2.5]}}) == "config: mid.ints[1]: expected int, got 2.5"
    assert _error(from_dict, Root, {"mid": {"mode": "exakt"}}) == \
        "config: mid.mode: expected one of \"fast\", \"exact\", got \"exakt\" (did you mean 'exact'?)"
    assert _error(from_dict, Root, {"lags": 1.0}) == "config: lags: expected tuple, got 1.0"
    assert _error(from_dict, Root, {"table": [1]}) == "config: table: expected dict, got [1]"
    assert _error(from_dict, Root, {"opt_leaf": 3}) == "config: opt_leaf: expected Leaf | none, got 3"
    assert "got [" in _error(from_dict, Leaf, {"name": list(range(100))}) and "..." in \
        _error(from_dict, Leaf, {"name": list(range(100))})
    assert _error(from_dict, Root, [1, 2]) == "config: expected a table of Root settings, got [1, 2]"
    assert _error(merge, Root(), {"commented": True}, where="--set") == "--set: commented: expected int, got true"


def test_sections_and_values_are_not_confused():
    assert _error(apply_overrides, Root(), ["mid=3"]) == \
        "--set: 'mid' is a section (Mid), not a value: set one of its keys, e.g. mid.leaf"
    assert _error(apply_overrides, Root(), ["scale.x=1"]) == "--set: 'scale' is a value (float), not a section"
    assert _error(parse_set, ["scale=1", "scale.x=2"]) == "--set 'scale.x=2': 'scale' was already set to a value"
    assert _error(parse_set, ["mid.pair=[1,2]", "mid=3"]) == "--set 'mid=3': 'mid' was already given keys of its own"
    # a section given as an inline table merges into the section
    cfg = apply_overrides(Root(), ["mid={maybe = 2}", "mid.leaf.n=5"])
    assert cfg.mid.maybe == 2.0 and cfg.mid.leaf.n == 5 and cfg.mid.pair == (2.0, 3.0)
    assert apply_overrides(Root(), ["opt_leaf.n=7"]).opt_leaf == Leaf(n=7)


def test_set_syntax():
    assert parse_set(["a.b=1", "a.c = 3.5", "d=none", "e=[0.01,0.01,0.02]", "f=cauchy", 'g="x = y"', "h=null",
                      "i=true", "j=1979-05-27", "a.b=2"]) == \
        {"a": {"b": 2, "c": 3.5}, "d": "none", "e": [0.01, 0.01, 0.02], "f": "cauchy", "g": "x = y", "h": None,
         "i": True, "j": "1979-05-27"}
    assert parse_set(["k=1\nw = 2"]) == {"k": "1\nw = 2"}  # one value per item, never extra keys
    assert _error(parse_set, ["scale"]) == "--set 'scale': expected KEY=VALUE, e.g. --set backend.robust=none"
    assert _error(parse_set, ["mid..x=1"]) == "--set 'mid..x=1': empty name in the key 'mid..x'"
    assert _error(parse_set, ["=1"]) == "--set '=1': empty name in the key ''"
    assert "empty value" in _error(parse_set, ["scale="])


def test_load_config_file_errors(tmp_path):
    def write(name, text):
        p = tmp_path / name
        p.write_text(text)
        return p

    assert load_config_file(write("ok.toml", "scale = 2\n[mid]\nmaybe = \"none\"\n")) == \
        {"scale": 2, "mid": {"maybe": "none"}}
    p = write("bad.toml", "scale = 2\n[mid]\nmaybe = = 3\n")
    assert _error(load_config_file, p) == f"{p}:3:9: bad TOML: Invalid value"
    p = write("bad.json", '{\n  "scale": 2,\n  "mid": \n}\n')
    assert _error(load_config_file, p) == f"{p}:4:1: bad JSON: Expecting value"
    p = write("dup.json", '{"scale": 1, "scale": 2}')
    assert _error(load_config_file, p) == f"{p}: bad JSON: duplicate key 'scale'"
    p = write("list.json", "[1, 2]")
    assert _error(load_config_file, p) == f"{p}: the top level must be a table of settings, got a list"
    assert _error(load_config_file, tmp_path / "none.toml") == f"{tmp_path / 'none.toml'}: config file not found"
    assert "unknown config file type '.yaml'" in _error(load_config_file, write("c.yaml", "a: 1"))
    (tmp_path / "dir.toml").mkdir()
    assert "cannot read config file" in _error(load_config_file, tmp_path / "dir.toml")
    p = tmp_path / "latin.toml"
    p.write_bytes(b"name = \"caf\xe9\"\n")
    assert _error(load_config_file, p) == f"{p}: not UTF-8 text (byte 11)"
    p = tmp_path / "bom.json"
    p.write_bytes(b"\xef\xbb\xbf{\"scale\": 1}")
    assert load_config_file(p) == {"scale": 1}


# ----------------------------------------------------------------------------- describe, argparse, resolve


def test_describe_reads_reasons_from_comments_and_metadata():
    rows = {key: rest for key, *rest in describe(Root)}
    assert list(rows) == ["mid.leaf.x", "mid.leaf.n", "mid.leaf.flag", "mid.leaf.name", "mid.pair", "mid.ints",
                          "mid.maybe", "mid.maybe_s", "mid.mode", "opt_leaf", "table", "lags", "scale", "commented",
                          "helped"]
    assert rows["commented"] == ["int", "3", "first line of the reason and its second line"]
    assert rows["helped"] == ["float", "0.1", "from the metadata"]
    assert rows["mid.pair"] == ["tuple[float, float]", "[2.0, 3.0]", ""]  # the parent's default; docstring ignored
    assert rows["mid.maybe"] == ["float | none", '"none"', ""]
    assert rows["mid.mode"][0] == 'one of "fast", "exact"'
    assert rows["opt_leaf"] == ["Leaf | none", '"none"', ""]
    assert rows["scale"][2] == ""  # a plain comment above another field is not a reason


def test_format_defaults_is_an_aligned_toml_listing():
    text = format_defaults(Root, width=60)
    lines = text.splitlines()
    assert lines[0].startswith("every default")
    entries = [ln for ln in lines[1:] if not ln.lstrip().startswith("#")]
    assert len(entries) == len(describe(Root))
    assert len({ln.index(" = ") for ln in entries}) == 1  # aligned
    assert "  # first line of the reason and its second line" in lines
    assert all(len(ln) <= 60 for ln in lines[1:] if ln.lstrip().startswith("# "))
    assert _from_listing(Root) == Root()
    parser = argparse.ArgumentParser(prog="x", epilog=text, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_config_arguments(parser)
    help_text = parser.format_help()
    assert text in help_text and "--config FILE" in help_text and "--set KEY=VALUE" in help_text


def test_resolve_applies_defaults_then_file_then_set(tmp_path):
    parser = add_config_arguments(argparse.ArgumentParser())
    p = tmp_path / "run.toml"
    p.write_text('scale = 2\ncommented = 4\n[mid]\nmaybe_s = "none"\n')
    args = parser.parse_args(["--config", str(p), "--set", "scale=3", "--set", "mid.leaf.n=9"])
    cfg = resolve(Root, args)
    assert (cfg.scale, cfg.commented, cfg.mid.maybe_s, cfg.mid.leaf.n) == (3.0, 4, None, 9)
    assert cfg.mid.pair == (2.0, 3.0)
    assert resolve(Root, parser.parse_args([])) == Root()
    base = Root(helped=7.0, commented=1)
    cfg = resolve(Root, parser.parse_args(["--config", str(p)]), base=base)
    assert (cfg.helped, cfg.commented) == (7.0, 4)
    p.write_text("scael = 2\n")
    assert _error(resolve, Root, parser.parse_args(["--config", str(p)])) == \
        f"{p}: unknown key 'scael' (did you mean 'scale'?)"
    p.write_text("scale = [\n")
    assert _error(resolve, Root, parser.parse_args(["--config", str(p)])).startswith(f"{p}:")
    with pytest.raises(TypeError):
        resolve(Root, parser.parse_args([]), base=Leaf())
