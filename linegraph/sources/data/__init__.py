"""Where the data files shipped inside the package are (readers are elsewhere).

* ``scenarios/NAME.json`` -- line-world maps and scenarios; format in :mod:`linegraph.sources.sim.world`.
* ``st_pere_pescador/`` -- the compact marina bundle (its ``README.md`` gives provenance);
  read by :mod:`linegraph.sources.datasets.marina_bundle`.

The files live here, not beside the checkout, so an installed wheel carries them;
``datasets/st_pere_pescador`` in the source tree is a link to the folder here.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["marina_dir", "scenario_dir"]


def _folder(name: str) -> Path:
    # A wheel installs as plain files, so the resource is a real folder; a Path lets callers
    # glob it and hand files to numpy/gzip (a zipped install is not supported).
    return Path(str(resources.files(__name__) / name))


def scenario_dir() -> Path:
    """The folder of the shipped map and scenario files ``NAME.json``."""
    return _folder("scenarios")


def marina_dir() -> Path:
    """The folder of the shipped marina bundle (St. Pere Pescador, Ribas et al. 2008)."""
    return _folder("st_pere_pescador")
