"""scripts/convert_marina.py on a tiny stand-in for the original files (the distribution outside the repository)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from linegraph.sources.datasets import format_pcd, load_bundled, load_original
from test_marina_loaders import (DGPS_HEADER_DIST, DGPS_ROWS, DVL_HEADER_DIST, DVL_ROWS, MTI_HEADER, MTI_VALUES,
                                 PID_HEADER, _grid_points, write)

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "convert_marina.py"


def _converter():
    spec = importlib.util.spec_from_file_location("convert_marina", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _fake_src(root: Path) -> Path:
    nav = root / "st_pere_pescador"
    pcd = root / "st_pere_pescador_keyframe_pcd"
    nav.mkdir(parents=True)
    pcd.mkdir()
    p = "_040825_1735_"
    write(nav / f"{p}DVL.log", DVL_HEADER_DIST + [f"{t}\t\t{r}" for t, r in DVL_ROWS])
    write(nav / f"{p}MTi.log", MTI_HEADER + MTI_VALUES)
    write(nav / f"{p}DGPS.log", DGPS_HEADER_DIST + DGPS_ROWS, final_eol=False)
    pid_row = "1093455407.074\t\t0 0 0 0 -0.018 1 0.024 1 0 1 0.01 1"
    write(nav / f"{p}PID.log", PID_HEADER + [pid_row, ""], eol="\r\n")
    write(nav / f"{p}SETUP.log", ["50 0.1 0.03141592653590"], final_eol=False)
    pings = [f"{1093455224.578 + 0.068 * i:.3f} {63224578 + 68 * i}" for i in range(600)]
    write(nav / f"{p}IS_timestamps.log", pings)
    (nav / "SOURCE.txt").write_text("nav provenance\n")
    # Beam 50 is theta = 1.5708 (pi/2 to 6 digits), so x prints as -0.0000 there.
    x, y = _grid_points([50, 199, 100, 3], [69, 70, 500, 250])
    assert format_pcd(x, y).count("\n-0.0000 ") == 1
    (pcd / "pclKeyFrame1.pcd").write_text(format_pcd(x, y))
    (pcd / "pclKeyFrame2.pcd").write_text(format_pcd(x[:2], y[:2]))
    write(pcd / "keyFrameTimeStamps.csv", ["keyFrame,keyFrameBeginning,keyFrameEnd",
                                          "1,1093455234.65563,1093455248.45663",
                                          "2,1093455248.45663,1093455262.25363"])
    (pcd / "SOURCE.txt").write_text("pcd provenance\n")
    return root


def test_converter_writes_a_loadable_deterministic_bundle(tmp_path, capsys):
    src = _fake_src(tmp_path / "src")
    conv = _converter()
    assert conv.main(["--src", str(src), "--out", str(tmp_path / "a")]) == 0
    assert conv.main(["--src", str(src), "--out", str(tmp_path / "b")]) == 0
    names = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert len(names) == 11 and "keyframe_scans.npz" in names
    for name in names:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    bundled = load_bundled(tmp_path / "a")
    orig = load_original(src / "st_pere_pescador", src / "st_pere_pescador_keyframe_pcd")
    for key in ("x", "y", "beam", "bin", "offsets"):
        np.testing.assert_array_equal(getattr(bundled.scans, key), getattr(orig.scans, key))
    np.testing.assert_array_equal(bundled.dvl.bottom_valid, orig.dvl.bottom_valid)
    assert "fixes x/y 0/0" in capsys.readouterr().out


def test_converter_refuses_off_grid_points(tmp_path):
    src = _fake_src(tmp_path / "src")
    x, y = _grid_points([5], [100])
    (src / "st_pere_pescador_keyframe_pcd" / "pclKeyFrame2.pcd").write_text(format_pcd(x + 0.02, y))
    with pytest.raises(ValueError, match="off the 200-beam"):
        _converter().main(["--src", str(src), "--out", str(tmp_path / "out")])
    assert not (tmp_path / "out" / "keyframe_scans.npz").exists()
