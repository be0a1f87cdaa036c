"""Every example command of README.md and docs/*.md still works.

Commands are taken from fenced and indented code blocks and from inline code spans that start
with ``linegraph``, ``.venv/bin/linegraph`` or ``python -m linegraph...``. Each is expanded
(``{a,b}`` and the placeholders ``B``, ``T``, ``S``, ``N``, ``attention_X``, ... into every
documented choice; ``[--flag]`` taken as given; ``DIR`` / ``PATH`` / ``vehicle.toml`` into
files of the test) and then:

* every ``--flag`` must be an option of its command, spelled in full (argparse would take an
  abbreviation), as its ``--help`` lists it;
* the command line is built in full with the real parser and config (subcommand, choices,
  ``--config``, ``--set`` keys and values, the config's own checks) but not run
  (:func:`linegraph.apps.commandline.stop_after_config`), and a scenario it names must exist;
* the quick ones run for real: ``--help``, ``scenarios``, ``bag-info`` and ``run --dry-run``
  on a simulated bag, ``simulate`` of a named scenario on a 10-s arena.

A span that names a command without being one (``linegraph run`` in a sentence) has its
``--help`` run; :data:`FRAGMENTS` lists the spans that name flags without being complete
commands, each with its reason, and only their flags are checked.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import itertools
import json
import re
import shlex
from pathlib import Path

import pytest

from linegraph.estimation.backends import BACKEND_NAMES
from linegraph.apps.cli import COMMANDS, main as cli_main
from linegraph.apps.commandline import ConfigBuilt, stop_after_config

ROOT = Path(__file__).resolve().parents[1]
DOC_FILES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

_FENCE = re.compile(r"^[ \t]*```[^\n]*\n(.*?)^[ \t]*```[^\n]*$", re.S | re.M)
_INDENTED = re.compile(r"(?:^(?: {4}|\t).*\n?)+", re.M)
_INLINE = re.compile(r"`([^`]+)`")
_PREFIX = re.compile(r"^(?:/usr/bin/time\s+)?(?:\.venv/bin/)?")
_START = re.compile(r"^(?:linegraph(?=\s|$)|python -m linegraph(?:\.[\w.]+)?(?=\s|$))")

#: spans that name flags of a command without being a whole command line: only their flags are checked
FRAGMENTS = {
    "linegraph run --bag ... --online": "the bag elided in a sentence about --online",
    "linegraph marina --backend isam2 --set KEY=VALUE ...": "the template of a table's rows, whose cells give the keys",
    "linegraph simulate/marina --out": "the 'where' column of docs/ROBUSTNESS.md: two commands' --out",
    "linegraph marina --data": "the 'where' column of docs/ROBUSTNESS.md: the flag under test",
    "linegraph marina --backend isam2": "the 'where' column of docs/ROBUSTNESS.md: the bundled run",
}

#: placeholder -> every value it stands for
CHOICES = {
    "B": BACKEND_NAMES, "T": ("I", "II", "III"), "S": ("multibeam", "lines"), "N": ("1",), "K": ("0",),
    "attention_X": ("attention_A", "attention_B", "attention_C", "attention_D"), "COMMAND": tuple(COMMANDS),
    "backend.association.method=M": ("backend.association.method=nn", "backend.association.method=jcbb"),
}

#: placeholder -> a file or value of the test (filled in by ``files``)
FILES = {"PATH": "bag", "survey.bag": "bag", "vehicle.toml": "toml", "NAME": "scenario", "PNG": "png",
         "docs/marina_mounting.png": "png", "OUT/config.json": "marina_config", "M": "3.5", "F": "1.5"}


# ----------------------------------------------------------------------------- extraction


def _commands_of_line(line: str) -> list[str]:
    """The linegraph commands of one shell line (``a && b; c  # comment``)."""
    line = re.sub(r"(^|\s)#.*$", "", line)
    out = []
    for part in re.split(r"&&|;|\|", line):
        part = _PREFIX.sub("", " ".join(part.split()))
        if _START.match(part):
            out.append(part)
    return out


def extract(text: str) -> list[tuple[int, str]]:
    """``(line number, command)`` of every example command in a markdown text, in order."""
    found = []
    for block in _FENCE.finditer(text):
        first = text.count("\n", 0, block.start(1)) + 1
        for i, line in enumerate(re.sub(r"\\\n", " \n", block.group(1)).split("\n")):
            found += [(first + i, c) for c in _commands_of_line(line)]
    blanked = _FENCE.sub(lambda m: "\n" * m.group(0).count("\n"), text)
    for block in _INDENTED.finditer(blanked):
        first = blanked.count("\n", 0, block.start()) + 1
        joined = re.sub(r"\\\n\s*", " ", block.group(0))
        found += [(first, c) for line in joined.split("\n") for c in _commands_of_line(line)]
    for span in _INLINE.finditer(blanked):
        command = _PREFIX.sub("", " ".join(span.group(1).split()))
        if _START.match(command):
            found.append((blanked.count("\n", 0, span.start()) + 1, command))
    return sorted(found)


def _documented():
    for path in DOC_FILES:
        for line, command in extract(path.read_text(encoding="utf-8")):
            yield pytest.param(path.name, command, id=f"{path.name}:{line}:{command[:60]}")


DOCUMENTED = list(_documented())


# ----------------------------------------------------------------------------- expansion


def expand(command: str) -> list[list[str]]:
    """Every command line ``command`` stands for, as argument lists: ``[--x]`` kept,
    ``{a,b}`` and the :data:`CHOICES` placeholders expanded (``--backend B``: one per backend)."""
    command = re.sub(r"\[(--[^\]]*)\]", r"\1", command)
    braces = re.findall(r"\{([\w,-]+)\}", command)
    lines = []
    for picks in itertools.product(*(b.split(",") for b in braces)):
        text = command
        for brace, pick in zip(braces, picks):
            text = text.replace("{" + brace + "}", pick, 1)
        lines.append(shlex.split(text))
    out = []
    for tokens in lines:
        options = [CHOICES.get(t, (t,)) for t in tokens]
        out += [list(choice) for choice in itertools.product(*options)]
    return out


def fill(tokens: list[str], files: dict[str, str]) -> list[str]:
    """The test's files for the placeholders: the value of ``--out`` a fresh folder, ``--data``
    the bundled marina, ``DIR`` / ``PATH`` / ... from :data:`FILES`."""
    out = []
    for i, token in enumerate(tokens):
        before = tokens[i - 1] if i else ""
        if before == "--out":
            token = files["out"]()
        elif before == "--data":
            token = files["data"]
        elif token in FILES:
            token = files[FILES[token]] if FILES[token] in files else FILES[token]
        out.append(token)
    return out


def entry(tokens: list[str]):
    """``(function, argv, help argv)``: the CLI's main or a ``python -m`` module's, and the
    arguments that show the command's own ``--help``."""
    if tokens[0] == "linegraph":
        argv = tokens[1:]
        words = argv[:2] if argv[:1] in (["experiment"], ["bench"]) else argv[:1]
        words = [w for w in words if not w.startswith("-")]
        return cli_main, argv, words + ["--help"]
    module = tokens[2]
    return importlib.import_module(module).main, tokens[3:], ["--help"]


def _call(func, argv: list[str]):
    """``func(argv)`` with stdout and stderr captured: ``(result, stdout, stderr)``; an exit is its code."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            result = func(argv)
        except SystemExit as exc:
            result = exc.code
        except ConfigBuilt as built:
            result = built
    return result, out.getvalue(), err.getvalue()


_HELP: dict = {}


def help_text(func, help_argv: list[str]) -> str:
    key = (func.__module__, tuple(help_argv))
    if key not in _HELP:
        code, out, err = _call(func, help_argv)
        assert code in (0, None), f"{' '.join(help_argv)} exits {code}: {err.strip()}"
        _HELP[key] = out
    return _HELP[key]


def check_flags(tokens: list[str]) -> None:
    """Every ``--flag`` of ``tokens`` is an option its command's ``--help`` lists, in full."""
    func, argv, help_argv = entry(tokens)
    text = help_text(func, help_argv)
    for flag in (t.split("=", 1)[0] for t in argv if t.startswith("--")):
        assert re.search(rf"(?<![\w-]){re.escape(flag)}(?![\w-])", text), \
            f"{' '.join(tokens)}: {flag} is not an option of {' '.join(help_argv[:-1]) or tokens[2]}"


def build(tokens: list[str]):
    """The config the command line builds (it runs nothing), or None for a command without one
    (a study with its own few flags: running it is the work, so only :func:`check_flags` holds it)."""
    func, argv, help_argv = entry(tokens)
    if "--config FILE" not in help_text(func, help_argv):
        return None
    with stop_after_config():
        result, out, err = _call(func, argv)
    assert result not in (2, 1), f"{' '.join(tokens)}: exit {result}: {err.strip()}"
    if isinstance(result, ConfigBuilt):
        cfg = result.config
        if isinstance(getattr(cfg, "scenario", None), str):
            from linegraph.sources.sim.world import load_map

            load_map(cfg.scenario)  # a name that no scenario has fails here
        return cfg
    return None


def runs_quickly(tokens: list[str]) -> bool:
    """A command worth running for real here: a few seconds at most."""
    argv = tokens[1:]
    if "--help" in argv or argv[:1] in (["scenarios"], ["bag-info"]) or argv == []:
        return True
    if argv[:1] == ["run"] and "--dry-run" in argv:
        return True
    return argv[:1] == ["simulate"] and "NAME" in argv


def run(tokens: list[str]) -> str:
    func, argv, _ = entry(tokens)
    if argv[:1] == ["simulate"]:
        argv = argv + ["--no-plot", "--quiet"]
    code, out, err = _call(func, argv)
    assert code in (0, None), f"{' '.join(tokens)}: exit {code}: {err.strip()}"
    return out


def is_mention(tokens: list[str]) -> bool:
    """``linegraph run`` in a sentence: a command's name, no flags and no arguments."""
    return tokens[0] == "linegraph" and not any(t.startswith("-") for t in tokens) and \
        entry(tokens)[2][:-1] == tokens[1:]


# ----------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """The files the placeholders stand for: a small simulated bag and its vehicle config, a
    10-s scenario, a marina config.json, fresh output folders."""
    from linegraph.config import dump_json
    from linegraph.sources.data import marina_dir, scenario_dir
    from linegraph.apps.jobs.marina import MarinaJobConfig
    from linegraph.sources.sim.harbour_bag import HarbourBagConfig, minimal_config_toml, write_harbour_bag

    root = tmp_path_factory.mktemp("docs")
    bag = write_harbour_bag(root / "survey.bag", "ros1", HarbourBagConfig(sonar="msis", seed=1))
    (root / "vehicle.toml").write_text(minimal_config_toml())
    data = json.loads((scenario_dir() / "filter_slam.json").read_text())
    data["trajectory"].update(legs=data["trajectory"]["legs"][:2], repeat=1)
    (root / "short.json").write_text(json.dumps(data))
    (root / "OUT").mkdir()
    (root / "OUT" / "config.json").write_text(dump_json(MarinaJobConfig()))
    counter = itertools.count()
    return {"bag": str(bag), "toml": str(root / "vehicle.toml"), "scenario": str(root / "short.json"),
            "png": str(root / "figure.png"), "marina_config": str(root / "OUT" / "config.json"),
            "data": str(marina_dir()), "out": lambda: str(root / f"out{next(counter)}")}


# ----------------------------------------------------------------------------- tests


def test_the_docs_have_commands_in_every_file():
    counts = {path.name: len(extract(path.read_text(encoding="utf-8"))) for path in DOC_FILES}
    print("documented commands per file:", counts)
    assert counts["README.md"] >= 25 and counts["OWN_DATA.md"] >= 5, counts
    documented = {c for path in DOC_FILES for _, c in extract(path.read_text(encoding="utf-8"))}
    assert set(FRAGMENTS) <= documented, set(FRAGMENTS) - documented  # no stale entry


@pytest.mark.parametrize("doc, command", DOCUMENTED)
def test_documented_command_parses_and_the_quick_ones_run(doc, command, files):
    if command in FRAGMENTS:
        for name in ("simulate", "marina") if "simulate/marina" in command else (None,):
            tokens = shlex.split(command.replace("simulate/marina", name) if name else command)
            check_flags([t for t in tokens if t not in ("...", "KEY=VALUE")])
        return
    for tokens in expand(command):
        if is_mention(tokens):
            help_text(*entry(tokens)[::2])
            continue
        quick = runs_quickly(tokens)
        tokens = fill(tokens, files)
        check_flags(tokens)
        if quick:
            run(tokens)
        else:
            build(tokens)


@pytest.mark.parametrize("broken, words", [
    ("linegraph simulate --scenaro loop --out DIR", ["--scenaro"]),
    ("linegraph simulate --scen loop --out DIR", ["--scen"]),  # an abbreviation argparse would take
    ("linegraph experiment compare --backends dr,nope --out DIR", ["nope"]),
    ("linegraph marina --backend isam2 --set backend.robus=none --out DIR", ["backend.robus"]),
    ("linegraph simulate --scenario no_such_arena --out DIR", ["no_such_arena"]),
    ("linegraph experiment tank --type IV --out DIR", ["IV"]),
])
def test_a_broken_command_fails_the_check(broken, words, files, tmp_path):
    with pytest.raises(Exception) as failure:
        for tokens in expand(broken):
            tokens = fill(tokens, files)
            check_flags(tokens)
            build(tokens)
    assert all(w in str(failure.value) for w in words), failure.value


def test_a_readme_with_a_renamed_flag_fails(files):
    readme = (ROOT / "README.md").read_text(encoding="utf-8").replace("--seeds 1-5", "--seed-list 1-5")
    broken = [c for _, c in extract(readme) if "--seed-list" in c]
    assert broken
    for command in broken:
        with pytest.raises(AssertionError, match="--seed-list"):
            for tokens in expand(command):
                check_flags(fill(tokens, files))
