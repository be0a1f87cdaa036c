"""Output folders are whole or absent: no stale files, no truncated files, no mixed runs,
and an unusable --out fails before any work."""

import os

import pytest

import linegraph.pipeline.outputs as outputs
from linegraph.cli import main
from linegraph.errors import ConfigError
from linegraph.outdir import atomic_write_text, check_output_folder, output_folder

SIM = ["simulate", "--backend", "dr", "--seed", "2", "--quiet"]


def _snapshot(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_a_rerun_leaves_no_stale_file(tmp_path):
    out = tmp_path / "run"
    assert main(SIM + ["--out", str(out)]) == 0
    assert (out / "trajectory.png").exists() and (out / "error.png").exists()
    assert main(SIM + ["--out", str(out), "--no-plot"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["config.json", "ground_truth.tum", "map.json", "metrics.json",
                                                     "trajectory.tum", "trajectory_aligned.tum"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_an_interrupt_while_writing_keeps_the_previous_folder(tmp_path, monkeypatch):
    out = tmp_path / "run"
    assert main(SIM + ["--out", str(out), "--no-plot"]) == 0
    before = _snapshot(out)

    def half_written(path, times, poses, *args, **kwargs):
        open(path, "w").write("# t x y\n0.0 1.0")  # a truncated file...
        raise KeyboardInterrupt                    # ...and Ctrl-C

    monkeypatch.setattr(outputs, "write_tum", half_written)
    assert main(SIM + ["--seed", "3", "--out", str(out), "--no-plot"]) == 130
    assert _snapshot(out) == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_a_folder_with_foreign_files_is_refused_before_the_run(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("do not delete")
    assert main(SIM + ["--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "thesis.tex" in err and err.count("\n") == 1
    assert _snapshot(out) == {"thesis.tex": b"do not delete"}


def test_an_unwritable_out_fails_before_any_work(tmp_path, monkeypatch):
    import linegraph.pipeline.job as job

    def no_backend(*a, **k):
        raise AssertionError("the run started")

    monkeypatch.setattr(job, "make_backend", no_backend)
    with pytest.raises(ConfigError, match="not-writable"):
        from linegraph.jobs.simulate import SimulateConfig, run_simulation

        run_simulation(SimulateConfig(), out="/proc/not-writable/x")
    if os.geteuid() != 0:  # root writes anywhere; the mode check means something only for users
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        with pytest.raises(ConfigError, match="not writable"):
            check_output_folder(ro / "x")


def test_output_folder_and_atomic_write_clean_up_on_failure(tmp_path):
    out = tmp_path / "o"
    with pytest.raises(RuntimeError):
        with output_folder(out, {"a.txt"}) as tmp:
            (tmp / "a.txt").write_text("x")
            raise RuntimeError("failed")
    assert not out.exists() and list(tmp_path.iterdir()) == []
    target = tmp_path / "f.json"
    target.write_text("old")

    with pytest.raises(TypeError):
        atomic_write_text(target, 12345)  # not text: nothing is replaced
    assert target.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["f.json"]
