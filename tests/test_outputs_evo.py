"""Run folders that evo reads correctly: the estimate in its own frame and in the
truth's, truth at the same stamps, headers that say frame, time and the evo command, no
unmarked unmeasured orientation, and files that give back metrics.json's errors.

The files are read here with a reader of our own (not :func:`read_tum`): ``#`` lines are
comments, as evo's TUM reader treats them; rows are 8 space-separated numbers.
"""

import json
import re

import numpy as np
import pytest

from linegraph.apps.cli import main
from linegraph.evaluation.outputs import ORIENTATION_NOT_MEASURED, read_tum, write_tum

COLUMNS = "# t x y z qx qy qz qw"


def parse_tum(path):
    """``(comment lines, (N, 8) rows)`` of a TUM file, comments being lines that start with '#'."""
    comments, rows = [], []
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            assert not rows, f"{path.name}: comment after the data"
            comments.append(line)
        else:
            fields = line.split(" ")
            assert len(fields) == 8, f"{path.name}: {line!r}"  # evo splits on single spaces
            rows.append([float(f) for f in fields])
    return comments, np.array(rows)


def stats(err):
    return {"mean": err.mean(), "std": err.std(), "max": err.max(), "rmse": np.sqrt(np.mean(err ** 2))}


def assert_reproduces(metrics, est, ref, prefix="xy_error"):
    """evo's trans_part APE over time-matched rows (z = 0) against metrics.json's ``prefix_*``."""
    assert np.array_equal(est[:, 0], ref[:, 0])  # the same stamps: evo pairs row i with row i
    err = np.linalg.norm(est[:, 1:4] - ref[:, 1:4], axis=1)
    for k, v in stats(err).items():
        assert v == pytest.approx(metrics[f"{prefix}_{k}"], abs=1e-6), k


def fit_first(est, ref, n):
    """What ``evo_ape --align --n_to_align n`` does: the least-squares rotation and translation
    (no scale) of the first n est positions onto ref's, applied to all (a fresh 3D Kabsch)."""
    a, b = est[:n, 1:4], ref[:n, 1:4]
    ma, mb = a.mean(0), b.mean(0)
    U, _, Vt = np.linalg.svd((b - mb).T @ (a - ma))
    S = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R = U @ S @ Vt
    out = est.copy()
    out[:, 1:4] = est[:, 1:4] @ R.T + (mb - R @ ma)
    return out


def evo_command(comments):
    (line,) = [c for c in comments if c.startswith("# metrics.json xy_error_*: ")]
    return line.split(": ", 1)[1]


def check_headers(folder, metrics):
    parsed = {n: parse_tum(folder / n) for n in ("trajectory.tum", "trajectory_aligned.tum", "ground_truth.tum")}
    for name, (comments, rows) in parsed.items():
        assert comments[-1] == COLUMNS and rows.shape[1] == 8 and len(rows) == metrics["keyframes"]
        assert any(c.startswith("# frame: ") for c in comments), name
        assert any("message time [s]" in c for c in comments), name
        evo = metrics["evaluation"]["evo_ape"]
        assert evo_command(comments) == evo.get(name, evo["trajectory_aligned.tum"]), name
        assert np.all(rows[:, 3:6] == 0.0)  # z, qx, qy: planar
    return parsed


def test_simulation_folder_without_fit_reproduces_metrics(tmp_path):
    out = tmp_path / "sim"
    assert main(["simulate", "--backend", "isam2", "--seed", "3", "--quiet", "--no-plot", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    files = check_headers(out, m)
    ev = m["evaluation"]
    assert ev["truth_heading_measured"] and ev["align_pairs"] == 0 and ev["pairs"] == m["keyframes"]
    assert ev["evo_ape"]["trajectory.tum"] == "evo_ape tum ground_truth.tum trajectory.tum --pose_relation trans_part"
    (_, est), (_, aligned), (gc, gt) = files["trajectory.tum"], files["trajectory_aligned.tum"], files["ground_truth.tum"]
    assert np.array_equal(est, aligned)  # no fit: the simulator's frame is the truth's
    assert not any(ORIENTATION_NOT_MEASURED in c for c in gc)
    assert np.ptp(gt[:, 6]) > 0.5  # the simulator's heading is measured, and written
    assert_reproduces(m, aligned, gt)


@pytest.fixture(scope="module")
def marina_folder(tmp_path_factory):
    from linegraph.apps.jobs.marina import run_marina

    out = tmp_path_factory.mktemp("marina")
    metrics = run_marina(out=out, plot=False, progress=False, scan_indices=range(12, 40)).metrics
    return out, metrics


def test_marina_folder_reproduces_metrics_from_either_trajectory(marina_folder):
    out, job_metrics = marina_folder
    m = json.loads((out / "metrics.json").read_text())
    assert {k: v for k, v in m.items() if k != "evaluation"} == job_metrics
    files = check_headers(out, m)
    ev = m["evaluation"]
    assert ev["truth"] == "DGPS" and ev["align_window_s"] == 300.0 and ev["fit"] == "whole trajectory"
    assert ev["align_pairs"] == ev["pairs"] == m["keyframes"]  # the fit of record uses every keyframe
    (_, est), (_, aligned), (_, gt) = files["trajectory.tum"], files["trajectory_aligned.tum"], files["ground_truth.tum"]
    assert_reproduces(m, aligned, gt)
    # the unaligned estimate is in W, not the DGPS frame: it gives metrics.json's errors only
    # after evo's fit over every pose
    raw = stats(np.linalg.norm(est[:, 1:4] - gt[:, 1:4], axis=1))
    assert abs(raw["mean"] - m["xy_error_mean"]) > 0.1
    comments = parse_tum(out / "trajectory.tum")[0]
    assert evo_command(comments) == ("evo_ape tum ground_truth.tum trajectory.tum --pose_relation trans_part "
                                     "--align")
    assert_reproduces(m, fit_first(est, gt, len(est)), gt)
    # the drift view: evo's fit over the first n poses, the keyframes of the first 300 s
    (window,) = [c for c in comments if c.startswith("# metrics.json xy_error_window_fit_*: ")]
    assert window.split(": ", 1)[1] == ev["evo_ape_window_fit"]
    n = int(re.fullmatch(r"evo_ape tum ground_truth.tum trajectory.tum --pose_relation trans_part "
                         r"--align --n_to_align (\d+)", ev["evo_ape_window_fit"]).group(1))
    assert 2 <= n < m["keyframes"]  # the window's fit uses only the first 300 s, so drift after it shows
    assert_reproduces(m, fit_first(est, gt, n), gt, prefix="xy_error_window_fit")
    t0 = est[0, 0]
    assert est[n - 1, 0] - t0 <= 300.0 < est[n, 0] - t0


def kabsch_2d(src, dst):
    """The least-squares rotation and translation (no scale) of src (N, 2) onto dst (N, 2),
    written afresh from the cross-covariance's SVD (Umeyama 1991 without scale)."""
    ms, md = src.mean(0), dst.mean(0)
    U, _, Vt = np.linalg.svd((dst - md).T @ (src - ms))
    R = U @ np.diag([1.0, np.linalg.det(U @ Vt)]) @ Vt
    return R, md - R @ ms


def test_marina_metrics_name_the_whole_fit_and_match_an_independent_one(marina_folder):
    out, _ = marina_folder
    m = json.loads((out / "metrics.json").read_text())
    assert m["fit"] == "whole trajectory" and m["fit_window_s"] is None and m["align_window_s"] == 300.0
    assert not any("full_fit" in k for k in m)  # the whole fit is the record, not a figure beside it
    _, est = parse_tum(out / "trajectory.tum")
    _, gt = parse_tum(out / "ground_truth.tum")
    pairs = np.isin(est[:, 0], gt[:, 0])
    p, g = est[pairs, 1:3], gt[:, 1:3]
    assert np.array_equal(est[pairs, 0], gt[:, 0]) and len(g) == m["xy_error_scored"]
    R, t = kabsch_2d(p, g)
    err = np.linalg.norm(p @ R.T + t - g, axis=1)
    for k, v in stats(err).items():
        assert abs(v - m[f"xy_error_{k}"]) < 1e-9, k
    assert abs(err[-1] - m["xy_error_final"]) < 1e-9
    assert np.degrees(np.arctan2(R[1, 0], R[0, 0])) == pytest.approx(m["align_rotation_deg"], abs=1e-6)
    # the drift view beside it is a different fit, and says so
    assert abs(m["xy_error_window_fit_mean"] - m["xy_error_mean"]) > 1e-3


def test_marina_truth_writes_no_unmarked_orientation(marina_folder):
    out, _ = marina_folder
    comments, rows = parse_tum(out / "ground_truth.tum")
    assert comments[0].startswith(f"# {ORIENTATION_NOT_MEASURED}: qx=qy=qz=0 qw=1 is a placeholder")
    assert "trans_part" in comments[0] and "--align_origin" in comments[0]
    assert np.all(rows[:, 4:7] == 0.0) and np.all(rows[:, 7] == 1.0)
    assert not json.loads((out / "metrics.json").read_text())["evaluation"]["truth_heading_measured"]
    assert np.isnan(read_tum(out / "ground_truth.tum")[1][:, 2]).all()
    # the estimate's heading is estimated, so its files carry it, unmarked
    for name in ("trajectory.tum", "trajectory_aligned.tum"):
        c, r = parse_tum(out / name)
        assert not any(ORIENTATION_NOT_MEASURED in x for x in c) and np.ptp(r[:, 6]) > 0.1


def test_write_tum_without_orientation_drops_the_heading_and_marks_it(tmp_path):
    t = np.array([0.0, 1.0])
    poses = np.array([[1.0, 2.0, 0.7], [3.0, 4.0, -1.2]])
    write_tum(tmp_path / "a.tum", t, poses, ["frame: test"], orientation=False)
    comments, rows = parse_tum(tmp_path / "a.tum")
    assert comments[0].startswith(f"# {ORIENTATION_NOT_MEASURED}") and comments[1:] == ["# frame: test", COLUMNS]
    assert rows[:, 6:].tolist() == [[0.0, 1.0], [0.0, 1.0]]
    write_tum(tmp_path / "b.tum", t, poses)
    tb, pb = read_tum(tmp_path / "b.tum")
    assert np.allclose(pb, poses, atol=1e-9) and np.array_equal(tb, t)
