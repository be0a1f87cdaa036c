"""The data files ship inside the package: found without the checkout, and declared for the wheel.

scripts/check_wheel.sh builds and installs the real wheel; these are the quick checks that
catch a data file the wheel would silently drop, or a path that only works in the checkout.
"""

import configparser
import fnmatch
import re
from pathlib import Path

import pytest

import linegraph
from linegraph.sources.data import marina_dir, scenario_dir
from linegraph.sources.datasets import default_bundle_dir, load_bundled
from linegraph.sources.datasets.marina_bundle import DATA_ENV, SCANS_FILE
from linegraph.sources.sim.world import available_maps, load_map

PACKAGE = Path(linegraph.__file__).resolve().parent
CHECKOUT = PACKAGE.parent


def package_data_globs() -> dict[str, list[str]]:
    """setup.cfg's ``[options.package_data]``: dotted package -> file patterns."""
    cfg = configparser.ConfigParser()
    cfg.read(CHECKOUT / "setup.cfg")
    return {pkg: [p for p in re.split(r"[,\s]+", globs) if p]
            for pkg, globs in cfg["options.package_data"].items()}


def test_data_folders_are_inside_the_package():
    for folder in (scenario_dir(), marina_dir()):
        assert PACKAGE in folder.resolve().parents
        assert folder.is_dir()
    assert (marina_dir() / SCANS_FILE).is_file()


def test_every_data_file_is_declared_for_the_wheel():
    globs = package_data_globs()
    files = [p for p in (PACKAGE / "sources" / "data").rglob("*")
             if p.is_file() and p.suffix != ".py" and "__pycache__" not in p.parts]
    assert len(files) >= 13 + 12  # 13 scenarios, the 12 files of the marina bundle
    for f in files:
        pkg = ".".join(f.parent.relative_to(CHECKOUT).parts)
        assert any(fnmatch.fnmatch(f.name, g) for g in globs.get(pkg, [])), \
            f"{f.relative_to(CHECKOUT)} is not in setup.cfg [options.package_data] {pkg}"


def test_user_facing_datasets_folder_is_the_shipped_bundle():
    """``datasets/st_pere_pescador`` of the checkout (README "Data") is the package's folder."""
    link = CHECKOUT / "datasets" / "st_pere_pescador"
    assert link.resolve() == marina_dir().resolve()
    assert sorted(p.name for p in link.iterdir()) == sorted(p.name for p in marina_dir().iterdir())


def test_default_bundle_dir_is_the_shipped_one_unless_overridden(monkeypatch, tmp_path):
    monkeypatch.delenv(DATA_ENV, raising=False)
    assert default_bundle_dir() == marina_dir()
    monkeypatch.setenv(DATA_ENV, str(tmp_path))
    assert default_bundle_dir() == tmp_path
    with pytest.raises(FileNotFoundError, match="no bundled marina data"):
        load_bundled()


def test_every_shipped_scenario_loads_by_name():
    names = sorted(p.stem for p in scenario_dir().glob("*.json"))
    assert names == available_maps() and "loop" in names
    for name in names:
        m = load_map(name)
        assert m.segments.shape[1:] == (2, 2) and len(m.segments) > 0
