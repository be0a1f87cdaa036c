"""Bad marina input is refused with a clear message instead of producing garbage."""

import gzip
import shutil

import pytest

from linegraph.apps.cli import main
from linegraph.errors import DataError
from linegraph.sources.marina.navigation import NavConfig, navigation_series
from tests.test_marina_pipeline import _tiny_logs


def test_navigation_refuses_a_truncated_dvl():
    dvl, mti = _tiny_logs()
    keep = dvl.time < 8.0  # the DVL file ends 12 s before the MTi's
    for name in ("time", "bottom_velocity", "bottom_valid", "water_velocity", "water_valid", "heading"):
        setattr(dvl, name, getattr(dvl, name)[keep])
    with pytest.raises(DataError, match="truncated or corrupt"):
        navigation_series(dvl, mti, NavConfig())
    # the same log passes when the user accepts the gap explicitly
    nav = navigation_series(dvl, mti, NavConfig(max_invalid_fraction=1.0))
    assert not nav.v_ok[-1]


def test_cli_refuses_a_truncated_bundle(tmp_path, capsys):
    from linegraph.sources.datasets import default_bundle_dir

    src = default_bundle_dir()
    bad = tmp_path / "bundle"
    shutil.copytree(src, bad)
    f = bad / "_040825_1735_DVL.log.gz"
    data = gzip.open(f).read()
    with gzip.open(f, "wb") as g:
        g.write(data[: len(data) // 2])
    with pytest.warns(Warning, match="truncated"):
        rc = main(["marina", "--backend", "dr", "--data", str(bad), "--set", "marina.verify_checksums=false",
                   "--out", str(tmp_path / "out"), "--quiet"])
    assert rc == 2
    assert "the DVL log (velocity) ends 1320.4 s early" in capsys.readouterr().err
    assert not (tmp_path / "out" / "trajectory.tum").exists()


def test_original_distribution_gives_the_same_run_as_the_bundle():
    """``--data`` on the original files reproduces the bundled run exactly: the bundle is lossless
    end to end. An optional external cross-check: it runs only when the original distribution
    is at ../shared/datasets beside the repository (not part of it), else it is skipped."""
    from pathlib import Path

    from linegraph.apps.jobs.marina import MarinaJobConfig, run_marina
    from linegraph.sources.marina.source import load_data

    originals = Path(__file__).resolve().parents[2] / "shared" / "datasets"
    if not (originals / "st_pere_pescador").is_dir():
        pytest.skip("optional external cross-check: original files not at ../shared/datasets")
    dr = MarinaJobConfig(backend_name="dr")
    a = run_marina(dr, load_data(originals), progress=False, plot=False).metrics
    b = run_marina(dr, load_data(None), progress=False, plot=False).metrics
    assert a["xy_error_mean"] == b["xy_error_mean"] and a["keyframes"] == b["keyframes"]
