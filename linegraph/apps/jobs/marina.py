"""``linegraph marina``: the St. Pere Pescador log through one backend, evaluated against DGPS.

Outputs as every run folder (:mod:`linegraph.evaluation.outputs`): ``trajectory.tum`` (keyframe
poses, log time s, in the estimate's frame W), ``trajectory_aligned.tum`` (the same, x east /
y north m after the rigid fit over the whole trajectory, the figure of record's, as
``evo_ape --align`` makes it; the first-300-s fit is the drift view in metrics.json's
``xy_error_window_fit_*``), ``ground_truth.tum`` (DGPS at the same times,
position only: its quaternions are marked placeholders), ``metrics.json`` (with the DGPS-free
map entropy and the evo commands that repeat its errors), ``map.json``,
``config.json`` (pass it back with ``--config`` to repeat the run exactly), ``trajectory.png``,
``error.png``, and ``map.geojson`` / ``trajectory.geojson`` (WGS84 about the first DGPS fix:
:mod:`linegraph.evaluation.gis`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from linegraph.estimation.backends import BACKEND_NAMES, BackendConfig, BackendObserver
from linegraph.config import to_dict
from linegraph.errors import ConfigError
from linegraph.estimation.backends.registry import BACKEND_FAMILIES
from linegraph.sources.marina.config import MarinaConfig, WallFamilies, marina_backend_config, with_walls
from linegraph.sources.marina.source import build_stream, load_data, marina_recording
from linegraph.apps.pipeline import JobResult, run_job
from linegraph.evaluation.outputs import check_run_folder


@dataclass(frozen=True)
class MarinaJobConfig:
    """What ``linegraph marina`` runs; defaults reproduce the README's main job."""

    #: which estimator runs (dr, isam2, batch, ekf, ukf)
    backend_name: str = "isam2"
    #: a bundle folder or the original distribution; None: the bundled copy
    data: Optional[str] = None
    marina: MarinaConfig = field(default_factory=MarinaConfig)
    backend: BackendConfig = field(default_factory=marina_backend_config)
    #: one landmark per wall, per backend family (the streak test, absorbed lines)
    walls: WallFamilies = field(default_factory=WallFamilies)

    def __post_init__(self) -> None:
        if self.backend_name not in BACKEND_NAMES:
            raise ConfigError(f"unknown backend {self.backend_name!r}; choose from {', '.join(BACKEND_NAMES)}")

    def resolved(self) -> tuple[MarinaConfig, BackendConfig]:
        """The log's and the backend's settings as ``backend_name`` runs them: ``walls`` of
        its family written into the extractor and association (:func:`with_walls`)."""
        return with_walls(self.marina, self.backend, self.walls.of(BACKEND_FAMILIES[self.backend_name]))


def run_marina(cfg: MarinaJobConfig = MarinaJobConfig(), data=None, out: Optional[str | Path] = None,
               plot: bool = True, progress: bool = True, scan_indices=None, t_end: float = np.inf,
               observers: Sequence[BackendObserver] = ()) -> JobResult:
    """Run ``cfg`` on the marina log (``data``: already loaded, else ``cfg.data``); write ``out`` when given.

    ``scan_indices`` / ``t_end`` restrict the run to some scans (tests, notebooks).
    """
    if out is not None:
        check_run_folder(out)  # before the log is read, not after it
    marina, backend = cfg.resolved()
    data = load_data(cfg.data, marina.verify_checksums) if data is None else data
    stream = build_stream(data, marina, scan_indices, t_end)
    rec = marina_recording(data, marina, stream)
    return run_job(rec, cfg.backend_name, backend, out, to_dict(cfg), plot, progress, observers)
