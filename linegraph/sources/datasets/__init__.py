"""Readers for real datasets; for now the St. Pere Pescador abandoned-marina log (Ribas et al. 2008).

* :mod:`~linegraph.sources.datasets.marina_nav` -- DVL, MTi, DGPS, PID, SETUP and ping-time logs in
  their original text formats.
* :mod:`~linegraph.sources.datasets.marina_sonar` -- the raw MSIS log ``_IS.log``, the key-frame point
  clouds (``.pcd``) and the recovery of every scan point's ping and time.
* :mod:`~linegraph.sources.datasets.marina_bundle` -- the compact copy in ``datasets/st_pere_pescador``
  (:func:`load_bundled`) and the same from the original files (:func:`load_original`).
* :mod:`~linegraph.sources.datasets.geo` -- DGPS latitude/longitude to local east/north metres.
* :mod:`~linegraph.limits` (``DataLimits``) -- every plausibility limit the loaders check (speed,
  rate, range, the longest pause between rows), in one place.

All loaders return frozen dataclasses of numpy arrays and raise :class:`MarinaFormatError`
(a :class:`~linegraph.errors.DataError`, so a :class:`ValueError`) naming file and line (or,
for the scan bundle, the field) for input they cannot read or whose values lie outside the
limits. Nothing is read at import time.
"""

from linegraph.sources.datasets._text import MarinaFileMissing, MarinaFormatError, MarinaFormatWarning
from linegraph.sources.datasets.geo import latlon_to_local, local_to_latlon
from linegraph.limits import LIMITS, DataLimits
from linegraph.sources.datasets.marina_bundle import (MarinaChecksumError, MarinaChecksumWarning, MarinaDataset,
                                              default_bundle_dir, find_log, load_bundled, load_original,
                                              read_scan_bundle, verify_bundle, write_scan_bundle)
from linegraph.sources.datasets.marina_nav import (DgpsLog, DvlLog, MtiLog, PidLog, PingTimes, SonarSetup,
                                           load_dgps, load_dvl, load_mti, load_pid, load_ping_times,
                                           load_setup, nmea_to_degrees, valid_fixes)
from linegraph.sources.datasets.marina_sonar import (KeyframeScans, KeyframeTimes, PointCloud, RawSonarLog,
                                             beam_to_ping, cloud_to_grid, format_keyframe_times, format_pcd,
                                             load_keyframe_scans,
                                             load_keyframe_times, load_pcd, load_raw_sonar, point_ping_rows,
                                             point_times, rotation_sense, scan_first_pings, scan_ping_rows,
                                             scan_ping_span)

__all__ = [
    "MarinaFileMissing", "MarinaFormatError", "MarinaFormatWarning", "latlon_to_local", "local_to_latlon",
    "LIMITS", "DataLimits",
    "MarinaDataset", "default_bundle_dir", "find_log", "load_bundled", "load_original",
    "read_scan_bundle", "write_scan_bundle", "MarinaChecksumError", "MarinaChecksumWarning", "verify_bundle",
    "DgpsLog", "DvlLog", "MtiLog", "PidLog", "PingTimes", "SonarSetup", "load_dgps", "load_dvl",
    "load_mti", "load_pid", "load_ping_times", "load_setup", "nmea_to_degrees", "valid_fixes",
    "KeyframeScans", "KeyframeTimes", "PointCloud", "RawSonarLog", "beam_to_ping", "cloud_to_grid",
    "format_keyframe_times", "format_pcd",
    "load_keyframe_scans", "load_keyframe_times", "load_pcd", "load_raw_sonar", "point_ping_rows",
    "point_times", "rotation_sense", "scan_first_pings", "scan_ping_rows", "scan_ping_span",
]
