"""Image-sonar survey bags that another author's generator might write, through ``linegraph run``.

Each case is the simulated harbour survey (:mod:`linegraph.sources.sim.harbour_bag`) with one thing
changed that another generator plausibly does differently -- the image's dtype and scale, the
bins, a published range_min, range_max, beams, field of view, frame rate, the MSIS head's step
and ping rate, a sector sweep, speckle, the noise floor and gain, more or fewer artefacts, a
sonar mounted with a yaw -- written as a bag (FLS: ProjectedSonarImage frames in ROS 2 MCAP;
MSIS: one beam a message in ROS 1) and run as a user would, with only the minimal vehicle config
(topics and the mounting). Prints a markdown table: iSAM2 mean / max XY error, dead reckoning's,
landmarks, coverage of the survey and the wall time of ``linegraph run``, and whether the case
meets the targets (mean <= half of DR and <= 0.4 m FLS / 0.5 m MSIS, 8-30 landmarks, 95 %
coverage).

    PYTHONPATH=$PWD python scripts/image_survey_sweep.py --out /tmp/sweep [--only msis] [--cases a,b]

Cases run one at a time (one core for the run); each bag is removed after its run.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from linegraph.sources.sim.harbour_bag import HarbourBagConfig, minimal_config_toml, write_harbour_bag

LIMITS = {"fls_image": 0.4, "msis_image": 0.5}
FORMATS = {"fls_image": "mcap", "msis_image": "ros1"}
YAW90 = (0.4, 0.0, float(np.pi / 2))

#: (name, sonar, HarbourBagConfig changes); laps 1 unless the changes say
CASES = [
    ("fls-base", "fls_image", {}),
    ("fls-2laps", "fls_image", {"laps": 2}),
    ("fls-uint16", "fls_image", {"image_scale": "uint16"}),
    ("fls-uint16-12bit", "fls_image", {"image_scale": "uint16", "image_full_scale": 4095.0}),
    ("fls-float32", "fls_image", {"image_scale": "float32"}),
    ("fls-db", "fls_image", {"image_scale": "db"}),
    ("fls-bins300", "fls_image", {"image_bins": 300}),
    ("fls-bins1500", "fls_image", {"image_bins": 1500}),
    ("fls-rmin1", "fls_image", {"image_range_min": 1.0}),
    ("fls-rmax20", "fls_image", {"range_max": 20.0, "image_bins": 400}),
    ("fls-rmax50", "fls_image", {"range_max": 50.0, "image_bins": 800}),
    ("fls-beams128", "fls_image", {"beams": 128}),
    ("fls-beams512", "fls_image", {"beams": 512}),
    ("fls-beams1024", "fls_image", {"beams": 1024, "image_bins": 400}),
    ("fls-fov60", "fls_image", {"fov_deg": 60.0}),
    ("fls-fov90", "fls_image", {"fov_deg": 90.0}),
    ("fls-rate2", "fls_image", {"image_rate": 2.0}),
    ("fls-rate15", "fls_image", {"image_rate": 15.0, "beams": 128, "image_bins": 300}),
    ("fls-nospeckle", "fls_image", {"speckle_looks": 0.0}),
    ("fls-speckle4", "fls_image", {"speckle_looks": 4.0}),
    ("fls-floor10x", "fls_image", {"image_background": 0.02}),
    ("fls-gain0.3", "fls_image", {"image_full_scale": 255.0 * 0.3}),
    ("fls-gain4", "fls_image", {"image_full_scale": 255.0 * 4}),
    ("fls-clean", "fls_image", {"artefact_scale": 0.0}),
    ("fls-art2", "fls_image", {"artefact_scale": 2.0}),
    ("fls-yaw90", "fls_image", {"mount": YAW90}),
    ("msis-base", "msis_image", {}),
    ("msis-2laps", "msis_image", {"laps": 2}),
    ("msis-uint16", "msis_image", {"image_scale": "uint16"}),
    ("msis-float32", "msis_image", {"image_scale": "float32"}),
    ("msis-db", "msis_image", {"image_scale": "db"}),
    ("msis-bins600", "msis_image", {"bin_size": 0.05}),
    ("msis-bins1500", "msis_image", {"bin_size": 0.02}),
    ("msis-rmin1", "msis_image", {"image_range_min": 1.0}),
    ("msis-rmax20", "msis_image", {"range_max": 20.0}),
    ("msis-rmax50", "msis_image", {"range_max": 50.0}),
    ("msis-step0.9", "msis_image", {"step_deg": 0.9}),
    ("msis-step0.9-40Hz", "msis_image", {"step_deg": 0.9, "ping_rate": 40.0}),
    ("msis-step3.6", "msis_image", {"step_deg": 3.6}),
    ("msis-step3.6-10Hz", "msis_image", {"step_deg": 3.6, "ping_rate": 10.0}),
    ("msis-10Hz", "msis_image", {"ping_rate": 10.0}),
    ("msis-sweep180", "msis_image", {"msis_sweep_deg": 180.0}),
    ("msis-nospeckle", "msis_image", {"speckle_looks": 0.0}),
    ("msis-speckle4", "msis_image", {"speckle_looks": 4.0}),
    ("msis-floor10x", "msis_image", {"image_background": 0.02}),
    ("msis-gain0.3", "msis_image", {"image_full_scale": 255.0 * 0.3}),
    ("msis-gain4", "msis_image", {"image_full_scale": 255.0 * 4}),
    ("msis-clean", "msis_image", {"artefact_scale": 0.0}),
    ("msis-art2", "msis_image", {"artefact_scale": 2.0}),
    ("msis-yaw90", "msis_image", {"mount": YAW90}),
    ("msis-seed1", "msis_image", {"seed": 1}),
    ("msis-seed2", "msis_image", {"seed": 2}),
]


def run_case(name: str, sonar: str, changes: dict, out: Path) -> dict:
    """Write the case's bag, run it with the minimal config, return its figures (and remove the bag)."""
    cfg = replace(HarbourBagConfig(sonar=sonar), **changes)
    case = out / name
    shutil.rmtree(case, ignore_errors=True)
    case.mkdir(parents=True)
    toml = case / "vehicle.toml"
    toml.write_text(minimal_config_toml(cfg.mount))
    fmt = FORMATS[sonar]
    bag = write_harbour_bag(case / ("survey.bag" if fmt == "ros1" else "survey"), fmt, cfg)
    cmd = [sys.executable, "-m", "linegraph.apps.cli", "run", "--bag", str(bag), "--config", str(toml),
           "--backend", "isam2", "--out", str(case / "run"), "--quiet", "--no-plot"]
    t = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t
    shutil.rmtree(bag) if bag.is_dir() else bag.unlink()
    if done.returncode != 0:
        return {"error": done.stderr.strip().splitlines()[-1][:120] if done.stderr.strip() else "failed"}
    m = json.loads((case / "run" / "metrics.json").read_text())
    m["wall_s"] = wall
    return m


def verdict(sonar: str, m: dict) -> str:
    if "error" in m:
        return "ERROR"
    misses = []
    if m["xy_error_mean"] > min(LIMITS[sonar], 0.5 * m["dr_xy_error_mean"]):
        misses.append("error")
    if not 8 <= m["landmarks"] <= 30:
        misses.append("landmarks")
    if (m.get("xy_error_coverage") or 0.0) < 0.95:
        misses.append("coverage")
    return "ok" if not misses else "MISS " + "+".join(misses)


def row(name: str, sonar: str, m: dict) -> str:
    if "error" in m:
        return f"| {name} | - | - | - | - | - | - | ERROR: {m['error']} |"
    return (f"| {name} | {m['xy_error_mean']:.3f} | {m['xy_error_max']:.3f} | {m['dr_xy_error_mean']:.2f} | "
            f"{m['landmarks']} | {100 * (m.get('xy_error_coverage') or 0):.1f} | {m['wall_s']:.1f} | "
            f"{verdict(sonar, m)} |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="work folder (one subfolder a case)")
    ap.add_argument("--only", choices=("fls", "msis"), help="only the FLS or only the MSIS cases")
    ap.add_argument("--cases", help="comma list of case names")
    args = ap.parse_args(argv)
    out = Path(args.out)
    wanted = set(args.cases.split(",")) if args.cases else None
    print("| case | mean [m] | max [m] | DR mean [m] | landmarks | coverage [%] | run [s] | targets |")
    print("|---|---|---|---|---|---|---|---|")
    results = {}
    for name, sonar, changes in CASES:
        if (wanted and name not in wanted) or (args.only and not name.startswith(args.only)):
            continue
        m = run_case(name, sonar, changes, out)
        results[name] = {k: v for k, v in m.items() if not isinstance(v, (list, dict))}
        print(row(name, sonar, m), flush=True)
    (out / "sweep.json").write_text(json.dumps(results, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
