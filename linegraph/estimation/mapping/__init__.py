"""Mappers on known poses (docs/METHOD.md §3): a GM-PHD mapper and a plain KF mapper.

Both take the vehicle pose as given and a frame of vehicle-frame line observations, move
the lines into W with ``g(z)`` and keep a map of ``(rho, theta)`` lines in W -- the
thesis's PHD-vs-KF mapping comparison. Import the modules directly
(:mod:`linegraph.estimation.mapping.phd`, :mod:`linegraph.estimation.mapping.kf`); nothing is done at import.
"""
