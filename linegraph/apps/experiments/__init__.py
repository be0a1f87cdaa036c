"""Experiments of the thesis, reproduced (docs/METHOD.md §6), and backend comparisons.

* :mod:`linegraph.apps.experiments.phd_vs_kf` -- GM-PHD vs KF line mapping on known poses in the
  five-wall arena (``linegraph experiment phd-vs-kf``);
* :mod:`linegraph.apps.experiments.compare` -- run several backends over several seeds on one
  scenario and tabulate the XY error (used by ``notebooks/compare_backends.ipynb``).

Import the modules directly; nothing is done at import.
"""
