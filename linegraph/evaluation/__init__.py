"""How good an estimate is, and the run folder that says so.

* ``evaluate`` -- XY error against truth after the recording's rigid alignment
* ``gis`` -- the trajectory and the map as GeoJSON (lat/lon) when the recording is geo-referenced
* ``outputs`` -- TUM / JSON / PNG files of a run, written whole or not at all
"""
