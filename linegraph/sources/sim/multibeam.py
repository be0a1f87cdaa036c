"""The full sonar chain in simulation: polar image -> points -> lines -> backend.

The trajectory, odometry noise and frame times are those of :func:`linegraph.sources.sim.scenario.simulate`
for the same seed; only the sensor differs. At each frame a multibeam image (MB2250 by
default, with background noise, speckle, dropouts and ghosts) is ray-cast from the sonar
pose, turned into first-peak points (docs/METHOD.md §4.3) and into lines by the frontend's extractor
(split and merge on category c by default); lines are moved to the vehicle frame through the
sensor mounting. Nothing of the ground truth reaches the backend.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from linegraph.frontend import extract_lines
from linegraph.frontend.image import extract_points
from linegraph.frontend.sensors import MB2250, SonarModel
from linegraph.frontend.simulate import simulate_image
from linegraph.geometry import compose
from linegraph.frontend.scan import sensor_line_to_vehicle
from linegraph.sources.sim.scenario import Scenario, Simulation, simulate
from linegraph.stream import LineScan


def image_to_observations(image, mount, method: str = "split_merge", category: str = "c",
                          min_length: float = 0.5, threshold: float = 0.01) -> list:
    """Lines of one polar image as vehicle-frame :class:`~linegraph.stream.LineObservation` s."""
    pts = extract_points(image.intensity, image.bearings, image.ranges, threshold=threshold)
    b, r, w = pts.category(category)
    out = []
    for line in extract_lines(b, r, w, method=method):
        if line.segment.length < min_length:
            continue  # short pieces are mostly clutter; the line sensor uses the same floor
        out.append(sensor_line_to_vehicle(mount, line.as_array(), line.cov, line.segment.endpoints()))
    return out


def simulate_multibeam(sc: Scenario, seed: int = 0, sensor: SonarModel = MB2250, method: str = "split_merge",
                       category: str = "c", pan=None) -> Simulation:
    """Like :func:`~linegraph.sources.sim.scenario.simulate`, with every frame's lines extracted from a
    simulated image. ``scan_walls`` lists the map segment hit by most beams of each line
    (``-1`` when none), for evaluation only."""
    base = simulate(sc, seed, pan=pan)
    rng = np.random.default_rng([seed, 3])
    walls = sc.map.segments
    events, scan_walls = [], []
    k = 0
    for ev in base.events:
        if not isinstance(ev, LineScan):
            events.append(ev)
            continue
        pose = base.scan_poses[k]
        mount = (sc.sensor.mount[0], sc.sensor.mount[1], sc.sensor.mount[2] + (0.0 if pan is None else pan(ev.t)))
        image = simulate_image(walls, compose(pose, mount), sensor, rng)
        obs = image_to_observations(image, mount, method, category, sc.sensor.min_length)
        events.append(LineScan(ev.t, tuple(obs)))
        hit = image.hit_segment[image.hit_segment >= 0]
        scan_walls.append(sorted(set(int(h) for h in np.unique(hit))) if hit.size else [])
        k += 1
    return replace(base, events=events, scan_walls=scan_walls)
