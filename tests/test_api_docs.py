"""The API reference (docs/api, built by scripts/build_api_docs.sh) stays whole.

The full nitpicky build takes about 30 s, so CI runs it once on its own (.ci/run) and the suite
keeps to what is cheap: every module a page documents imports, every public module of a
documented package is on some page, every page is in the index's toctree, and, when Sphinx is
installed (the ``docs`` extra), one small page builds with warnings as errors.
"""

from __future__ import annotations

import importlib
import importlib.util
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import linegraph

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs" / "api"
PACKAGE = Path(linegraph.__file__).parent
DIRECTIVE = re.compile(r"^\.\. auto(module|class|exception|function)::\s*(\S+)", re.M)


def documented() -> dict[str, set[str]]:
    """``{kind: names}`` of every autodoc directive on the pages."""
    found: dict[str, set[str]] = {}
    for page in DOCS.glob("*.rst"):
        for kind, name in DIRECTIVE.findall(page.read_text()):
            found.setdefault(kind, set()).add(name)
    return found


def public_modules(package: str) -> set[str]:
    """The modules of ``package`` (one level down) whose names do not start with ``_``."""
    folder = PACKAGE.parent.joinpath(*package.split("."))
    return {f"{package}.{p.stem}" for p in folder.glob("*.py") if not p.stem.startswith("_")}


def test_every_documented_module_and_object_imports():
    found = documented()
    assert len(found["module"]) > 50, "the pages document too few modules to be the reference"
    for name in found["module"]:
        importlib.import_module(name)
    for name in found.get("class", set()):
        module, _, attr = name.rpartition(".")
        assert hasattr(importlib.import_module(module), attr), f"{name} is on a page but not in {module}"


def test_every_public_module_of_a_documented_package_is_on_a_page():
    modules = documented()["module"]
    packages = {m for m in modules if (PACKAGE.parent.joinpath(*m.split(".")) / "__init__.py").is_file()}
    assert {"linegraph.estimation.backends", "linegraph.apps.pipeline", "linegraph.apps.ros", "linegraph.sources.bags"} <= packages
    missing = sorted(m for p in packages for m in public_modules(p) - modules)
    assert not missing, f"public modules on no page of docs/api: {missing}"


def test_index_lists_every_page_and_links_the_method():
    index = (DOCS / "index.rst").read_text()
    toctree = index.split(".. toctree::", 1)[1]
    pages = {p.stem for p in DOCS.glob("*.rst")} - {"index"}
    assert pages == set(re.findall(r"^   (\w+)$", toctree, re.M))
    # the link is relative to the built index, docs/api/_build/html/index.html
    target = re.search(r"^\.\. _docs/METHOD\.md: (\S+)$", index, re.M).group(1)
    assert (DOCS / "_build" / "html" / target).resolve() == ROOT / "docs" / "METHOD.md"


@pytest.mark.skipif(importlib.util.find_spec("sphinx") is None, reason="sphinx is not installed (the docs extra)")
def test_one_page_builds_with_warnings_as_errors(tmp_path):
    """errors.rst with the real conf.py, -W: a reST slip in those docstrings fails it. Not
    nitpicky: the page alone cannot resolve references to the other pages."""
    src = tmp_path / "src"
    src.mkdir()
    shutil.copy(DOCS / "conf.py", src)
    shutil.copy(DOCS / "errors.rst", src)
    (src / "index.rst").write_text("one page\n========\n\n.. toctree::\n\n   errors\n")
    out = tmp_path / "html"
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-b", "html", "-W", "--keep-going", "-q",
                           "-D", "nitpicky=0", str(src), str(out)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    html = (out / "errors.html").read_text()
    for anchor in ("linegraph.errors.DataError", "linegraph.errors.ConfigError", "linegraph.limits.MAX_ANGLE"):
        assert f'id="{anchor}"' in html
