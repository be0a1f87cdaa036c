"""Message definitions of sonar images that no rosbags type store ships, as ``.msg`` text.

``marine_acoustic_msgs`` (2.x, ROS 1 and ROS 2) and its older name ``acoustic_msgs`` define
the polar image of an imaging sonar: ``ProjectedSonarImage`` = header, ``PingInfo``, one unit
vector per beam, the range of each bin, and the pixels as ``SonarImageData`` (raw bytes of one
of ten sample types, one row per range bin, ``beam_count`` samples a row). The field lists
below are the package's, written here so that a bag without embedded definitions (ROS 2
sqlite3 before Iron) can be read and so that linegraph can write such bags; a bag that carries
its definitions (ROS 1 connection headers, MCAP schemas) is read with its own.

:func:`register` adds them to a type store, for both package names.
"""

from __future__ import annotations

#: the package names the definitions are registered under: the current, and the name before
#: the 2.0 rename (the same fields)
PACKAGES = ("marine_acoustic_msgs", "acoustic_msgs")

PING_INFO = """\
# centre frequency, Hz (0: unknown)
float32 frequency
# sound speed the ranges were computed with, m/s (0: unknown)
float32 sound_speed
# -3 dB beam widths, rad, one per beam (may be empty)
float32[] tx_beamwidths
float32[] rx_beamwidths
"""

SONAR_IMAGE_DATA = """\
bool is_bigendian
uint32 DTYPE_UINT8=0
uint32 DTYPE_INT8=1
uint32 DTYPE_UINT16=2
uint32 DTYPE_INT16=3
uint32 DTYPE_UINT32=4
uint32 DTYPE_INT32=5
uint32 DTYPE_UINT64=6
uint32 DTYPE_INT64=7
uint32 DTYPE_FLOAT32=8
uint32 DTYPE_FLOAT64=9
uint32 dtype
# samples per row (one row per range bin)
uint32 beam_count
uint8[] data
"""

PROJECTED_SONAR_IMAGE = """\
std_msgs/Header header
PingInfo ping_info
# one unit vector per beam, in the sonar's frame
geometry_msgs/Vector3[] beam_directions
# centre of each range bin, m: not necessarily equally spaced, nor starting at 0
float32[] ranges
SonarImageData image
"""

#: the names of the three messages, and their text
DEFINITIONS = {"PingInfo": PING_INFO, "SonarImageData": SONAR_IMAGE_DATA,
               "ProjectedSonarImage": PROJECTED_SONAR_IMAGE}


def sonar_image_types() -> dict:
    """The rosbags field definitions of the three messages under both package names."""
    from rosbags.typesys import get_types_from_msg

    types: dict = {}
    for package in PACKAGES:
        for name, text in DEFINITIONS.items():
            types.update(get_types_from_msg(text, f"{package}/msg/{name}"))
    return types


def register(store) -> None:
    """Add the sonar image messages to the rosbags type store ``store``."""
    store.register(sonar_image_types())
