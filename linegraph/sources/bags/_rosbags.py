"""The one place that knows rosbags' modules: type stores, and the errors it raises on bad files.

rosbags is imported inside these functions because importing it and building a type store
takes about 0.4 s, which a ``linegraph`` command that reads no bag should not pay.
"""

from __future__ import annotations

import functools

from linegraph.sources.bags.msgdefs import register


@functools.lru_cache(maxsize=None)
def typestore(ros1: bool):
    """The message types linegraph writes with, and reads bags without definitions with:
    ROS 1 Noetic, or ROS 2 Humble (the types linegraph reads are the same in every ROS 2 release),
    each with the sonar image messages of :mod:`linegraph.sources.bags.msgdefs` added."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    register(store)
    return store


def any_reader(path):
    """An unopened ``rosbags.highlevel.AnyReader`` of one bag (ROS 1 file, ROS 2 folder or storage file)."""
    from rosbags.highlevel import AnyReader

    return AnyReader([path], default_typestore=typestore(False))


def writer(path, fmt: str):
    """An unopened rosbags writer: ROS 1 for ``fmt == "ros1"``, else ROS 2 with that storage plugin."""
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin, Writer as Writer2

    if fmt == "ros1":
        return Writer1(path)
    plugin = StoragePlugin.SQLITE3 if fmt == "sqlite3" else StoragePlugin.MCAP
    return Writer2(path, version=Writer2.VERSION_LATEST, storage_plugin=plugin)
