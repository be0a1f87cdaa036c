"""Attention: where to point the sonar (docs/METHOD.md §5).

* :func:`choose_pan` -- the attentive pan choice (A1 / A2) from a pose and map segments;
* :func:`salience_maps` -- the weights, ``S_comb``, IoLR and ``S_map`` behind it (plots);
* :class:`PanTiltUnit` -- the PTU model (mechanical limits, 2-degree steps, rate limit);
* :func:`make_policy` -- the sensor configurations P1, P2, P3, A1, A2 behind one interface.

* :mod:`.director` -- :class:`~.director.AttentionDirector`: the next pan from a backend's
  estimate (the simulated closed loop's and the online API's one path), and
  :class:`~.director.PtuCommand`.

Layers: the policies use only :mod:`linegraph.geometry` (and the error types); the director
reads a backend's estimate, never the simulator. Importing it does no work.
"""

from linegraph.attention.grid import Grid, make_grid, spiral_grid, square_grid
from linegraph.attention.local_map import LocalMap, local_map
from linegraph.attention.policies import (
    POLICY_NAMES,
    AlongMotion,
    Attentive,
    FixedWorld,
    Forward,
    Policy,
    Sweep,
    make_policy,
)
from linegraph.attention.ptu import PanTiltUnit, PTUConfig, PTUState
from linegraph.attention.salience import (
    SalienceMaps,
    attend,
    bearing_to_pan,
    choose_pan,
    circular_mean,
    quantise_pan,
    salience_maps,
    sweep_target,
)
from linegraph.attention.weights import Weights, iolr, segment_weights

__all__ = [
    "POLICY_NAMES", "AlongMotion", "Attentive", "FixedWorld", "Forward", "Grid", "LocalMap", "PTUConfig", "PTUState",
    "PanTiltUnit", "Policy", "SalienceMaps", "Sweep", "Weights",
    "attend", "bearing_to_pan", "choose_pan", "circular_mean", "iolr", "local_map", "make_grid", "make_policy", "quantise_pan",
    "salience_maps", "segment_weights", "spiral_grid", "square_grid", "sweep_target",
]
