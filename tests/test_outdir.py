"""Output folders are whole or absent: no stale files, no truncated files, no mixed runs,
and an unusable --out fails before any work."""

import os

import pytest

import linegraph.evaluation.outputs as outputs
from linegraph.apps.cli import main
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
    import linegraph.apps.pipeline.job as job

    def no_backend(*a, **k):
        raise AssertionError("the run started")

    monkeypatch.setattr(job, "make_backend", no_backend)
    with pytest.raises(ConfigError, match="not-writable"):
        from linegraph.apps.jobs.simulate import SimulateConfig, run_simulation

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


# -- checked before any work -------------------------------------------------------------------

import errno
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import linegraph.outdir as outdir
from linegraph.sources.sim.harbour_bag import minimal_config_toml

REPO = Path(__file__).resolve().parents[1]


def _forbid(monkeypatch, target: str, attr: str) -> None:
    """Make ``target.attr`` fail the test if it is called: it is the work the check must precede."""
    import importlib

    def started(*a, **k):
        raise AssertionError(f"{target}.{attr} ran before --out was checked")

    monkeypatch.setattr(importlib.import_module(target), attr, started)


#: every command that takes --out, and the first heavy step each does
COMMANDS = [
    (SIM, "linegraph.apps.jobs.simulate", "simulate_stream"),
    (["simulate", "--sensor", "multibeam", "--quiet"], "linegraph.apps.jobs.simulate", "simulate_stream"),
    (["marina", "--backend", "dr", "--quiet"], "linegraph.apps.jobs.marina", "load_data"),
    (["run", "--bag", "any.bag", "--config", "VEHICLE"], "linegraph.apps.jobs.run", "bag_recording"),
    (["run", "--bag", "any.bag", "--config", "VEHICLE", "--online"], "linegraph.apps.jobs.run", "_online"),
    (["bench", "graph", "--quick"], "linegraph.apps.commandline", "write_config"),
    (["experiment", "tank", "--quiet"], "linegraph.apps.experiments.tank", "run_tank"),
    (["experiment", "compare", "--quiet"], "linegraph.apps.experiments.compare", "compare_backends"),
    (["experiment", "pier", "--quiet"], "linegraph.apps.commandline", "write_config"),
    (["experiment", "phd-vs-kf", "--quiet"], "linegraph.apps.experiments.phd_vs_kf", "run_experiment"),
    (["experiment", "select", "--quiet"], "linegraph.apps.studies.marina_select", "load_data"),
    (["experiment", "harbour-bag"], "linegraph.apps.experiments.harbour_bag", "run_experiment"),
]


@pytest.mark.parametrize("argv, target, heavy", COMMANDS, ids=[f"{argv[0]}-{heavy}-{i}" for i, (argv, _, heavy) in
                                                               enumerate(COMMANDS)])
def test_an_out_below_a_file_is_refused_before_any_work(tmp_path, monkeypatch, capsys, argv, target, heavy):
    (tmp_path / "file").write_text("a file")
    (tmp_path / "vehicle.toml").write_text(minimal_config_toml())  # a valid config: only --out is wrong
    argv = [str(tmp_path / "vehicle.toml") if a == "VEHICLE" else a for a in argv]
    _forbid(monkeypatch, target, heavy)
    assert main(argv + ["--out", str(tmp_path / "file" / "sub")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{tmp_path / 'file'} is a file, not a folder" in err


@pytest.mark.parametrize("bad", ["/proc/self/out", "/sys/kernel/out", "/proc"])
def test_a_kernel_filesystem_is_refused(bad, monkeypatch):
    _forbid(monkeypatch, "linegraph.apps.jobs.simulate", "simulate_stream")
    from linegraph.apps.jobs.simulate import SimulateConfig, run_simulation

    with pytest.raises(ConfigError, match=f"--out {bad}: is under /(proc|sys), a kernel filesystem"):
        run_simulation(SimulateConfig(), out=bad)


def test_a_folder_that_cannot_be_written_is_refused(tmp_path, monkeypatch):
    """The probe folder, not the mode bits, decides (root writes anywhere, a read-only mount nowhere)."""
    real_mkdir = Path.mkdir

    def read_only(self, *a, **k):
        if ".probe-" in self.name:
            raise PermissionError(errno.EROFS, "Read-only file system", str(self))
        return real_mkdir(self, *a, **k)

    monkeypatch.setattr(Path, "mkdir", read_only)
    with pytest.raises(ConfigError, match=r"the folder .* is not writable \(Read-only file system\)"):
        check_output_folder(tmp_path / "x")
    assert list(tmp_path.iterdir()) == []


# -- symlinks are followed -----------------------------------------------------------------------

def _write_run(out, text, files=("a.txt", "b.txt")):
    with output_folder(out, set(files)) as tmp:
        for name in files:
            (tmp / name).write_text(text)


def test_a_symlinked_out_is_written_into_its_target_and_keeps_the_link(tmp_path):
    target = tmp_path / "runs" / "7"
    _write_run(target, "first")
    link = tmp_path / "latest"
    link.symlink_to(target)
    _write_run(link, "second")
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert _snapshot(target) == {"a.txt": b"second", "b.txt": b"second"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["latest", "runs"]
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == ["7"]


def test_a_dangling_link_gets_its_target_and_a_link_to_a_file_is_refused(tmp_path):
    link = tmp_path / "latest"
    link.symlink_to(tmp_path / "new")
    _write_run(link, "x")
    assert link.is_symlink() and _snapshot(tmp_path / "new") == {"a.txt": b"x", "b.txt": b"x"}
    (tmp_path / "f").write_text("")
    (tmp_path / "to_file").symlink_to(tmp_path / "f")
    with pytest.raises(ConfigError, match="exists and is not a folder"):
        check_output_folder(tmp_path / "to_file")


# -- a kill at any step of the swap loses no run ---------------------------------------------------

#: a child that writes a run into argv[1] with text argv[2] and SIGKILLs itself at a step:
#: "writing" (half the files written), "replace-N" (just before the N-th rename of the swap),
#: "cleanup" (the new run in place, the old not yet removed)
KILLED_RUN = textwrap.dedent("""
    import os, shutil, signal, sys
    import linegraph.outdir as od
    out, text, step = sys.argv[1:4]
    die = lambda: os.kill(os.getpid(), signal.SIGKILL)
    calls = [0]
    real_replace = os.replace
    def replace(a, b):
        calls[0] += 1
        if step == f"replace-{calls[0]}":
            die()
        real_replace(a, b)
    os.replace = replace
    shutil.rmtree = lambda *a, **k: die() if step == "cleanup" else None
    with od.output_folder(out, {"a.txt", "b.txt"}) as tmp:
        (tmp / "a.txt").write_text(text)
        if step == "writing":
            die()
        (tmp / "b.txt").write_text(text)
""")


def _killed_run(out, text, step):
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.run([sys.executable, "-c", KILLED_RUN, str(out), text, step], env=env, timeout=60)
    assert proc.returncode == -signal.SIGKILL


def _whole_runs(parent, name):
    """The contents of every folder that holds a whole run of ``name``: ``name`` and its hidden states."""
    folders = [p for p in parent.iterdir() if p.name == name or p.name.startswith(f".{name}.")]
    return [_snapshot(p) for p in folders if p.is_dir() and sorted(x.name for x in p.iterdir()) == ["a.txt", "b.txt"]]


PREVIOUS = {"a.txt": b"previous", "b.txt": b"previous"}
NEW = {"a.txt": b"new", "b.txt": b"new"}


@pytest.mark.parametrize("step, recovered", [("writing", PREVIOUS), ("replace-1", PREVIOUS), ("replace-2", PREVIOUS),
                                             ("replace-3", PREVIOUS), ("cleanup", NEW)])
def test_a_kill_at_any_step_of_the_swap_keeps_a_whole_run(tmp_path, step, recovered):
    out = tmp_path / "run"
    _write_run(out, "previous")
    _killed_run(out, "new", step)
    whole = _whole_runs(tmp_path, "run")
    assert PREVIOUS in whole or NEW in whole  # at the kill: a whole run is on disk
    assert not out.exists() or _snapshot(out) in (PREVIOUS, NEW)  # never a mix under the name
    check_output_folder(out, {"a.txt", "b.txt"})  # the next run recovers before it works
    assert _snapshot(out) == recovered
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # the dead run's leftovers are gone


@pytest.mark.parametrize("step", ["replace-1", "replace-2"])
def test_a_killed_first_run_leaves_no_folder_or_its_complete_one(tmp_path, step):
    """Without a previous run the second rename of the swap is ready -> out: a run killed before it
    was marked complete leaves nothing; one killed after is complete and is promoted."""
    out = tmp_path / "run"
    _killed_run(out, "new", step)
    assert check_output_folder(out, {"a.txt", "b.txt"}) == out
    if step == "replace-1":
        assert not out.exists()
    else:
        assert _snapshot(out) == NEW
    assert [p.name for p in tmp_path.iterdir()] == ([] if step == "replace-1" else ["run"])


# -- leftovers of dead runs go, a live run's stay ----------------------------------------------------

def _leftover(parent, name, pid):
    folder = parent / f".run.{name}-{pid}"
    folder.mkdir()
    (folder / "a.txt").write_text("left")
    return folder


def test_leftovers_of_dead_runs_are_removed_and_a_live_runs_kept(tmp_path, monkeypatch):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    dead_pid = int(dead.stdout)
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        out = tmp_path / "run"
        _write_run(out, "previous")
        for state in ("partial", "ready", "old"):
            _leftover(tmp_path, state, dead_pid)
        kept = _leftover(tmp_path, "partial", live.pid)
        _write_run(out, "new")
        assert _snapshot(out) == {"a.txt": b"new", "b.txt": b"new"}
        assert sorted(p.name for p in tmp_path.iterdir()) == [kept.name, "run"]
        monkeypatch.setattr(outdir, "STALE_AFTER_S", -1.0)  # an old one: the live PID may be reused
        check_output_folder(out)
        assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    finally:
        live.kill()
        live.wait()


#: a child that writes a run into argv[1]: each file holds argv[2]; it starts when both children
#: are ready (files in argv[3]) and pauses before every rename, so the two swaps overlap
SLOW_RUN = textwrap.dedent("""
    import os, sys, time
    from pathlib import Path
    import linegraph.outdir as od
    out, text, gate = sys.argv[1], sys.argv[2], Path(sys.argv[3])
    (gate / text).touch()
    while len(list(gate.iterdir())) < 2:
        time.sleep(0.01)
    real_replace = os.replace
    os.replace = lambda a, b: (time.sleep(0.1), real_replace(a, b))
    with od.output_folder(out, {f"{i}.txt" for i in range(5)}) as tmp:
        for i in range(5):
            (tmp / f"{i}.txt").write_text(text)
            time.sleep(0.02)
""")


def test_two_concurrent_runs_into_one_out_give_one_whole_run(tmp_path):
    out, gate = tmp_path / "run", tmp_path / "gate"
    gate.mkdir()
    _write_run(out, "previous", files=[f"{i}.txt" for i in range(5)])
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    procs = [subprocess.Popen([sys.executable, "-c", SLOW_RUN, str(out), text, str(gate)], env=env)
             for text in ("one", "two")]
    assert [p.wait(timeout=60) for p in procs] == [0, 0]  # neither run fails on the other's swap
    contents = set(_snapshot(out).values())
    assert len(contents) == 1 and contents <= {b"one", b"two"} and len(_snapshot(out)) == 5
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gate", "run"]


# -- a full disk ---------------------------------------------------------------------------------------

def test_a_full_disk_is_one_line_and_keeps_the_previous_folder(tmp_path, monkeypatch, capsys):
    out = tmp_path / "run"
    assert main(SIM + ["--out", str(out), "--no-plot"]) == 0
    before = _snapshot(out)

    def disk_full(path, *args, **kwargs):
        open(path, "w").write("# t x y\n0.0")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(outputs, "write_tum", disk_full)
    assert main(SIM + ["--seed", "3", "--out", str(out), "--no-plot"]) == 2
    err = capsys.readouterr().err
    assert err == f"linegraph: error: --out {out}: no space left on device while writing trajectory.tum\n"
    assert _snapshot(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_a_full_disk_in_an_atomic_write_names_the_file_and_keeps_the_old(tmp_path, monkeypatch):
    target = tmp_path / "results.json"
    target.write_text("old")

    def disk_full(self, *a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(Path, "write_text", disk_full)
    with pytest.raises(ConfigError, match=f"no space left on device while writing {target}$"):
        atomic_write_text(target, "new")
    monkeypatch.undo()
    assert target.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["results.json"]
