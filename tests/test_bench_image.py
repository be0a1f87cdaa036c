"""bench image --speed-only: the timing section alone through the CLI; refused for other benchmarks."""

import json

from linegraph.apps.bench import image
from linegraph.apps.cli import main


def test_speed_only_times_every_chain_beside_opencv(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(image, "ROUNDS", 1)      # one timed round: the table, not the figures
    assert main(["bench", "image", "--speed-only", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "OpenCV-only chain" in out and "adaptive" in out and "by intensity scale" not in out
    res = json.loads((tmp_path / "bench_image.json").read_text())
    assert set(res) == {"speed", "config"} and res["speed"]["shape"] == [1000, 512]
    assert res["speed"]["rows"]["OpenCV-only chain"]["x_opencv"] == 1.0


def test_speed_only_is_refused_for_another_benchmark(capsys):
    assert main(["bench", "graph", "--speed-only"]) == 2
    assert "--speed-only applies to 'bench image' only" in capsys.readouterr().err
