"""rosbags' ROS 2 Jazzy typestore, shared by the bag tools and the CDR codecs.

A module of its own so that the nodes, which need only the codecs
(:mod:`auv_sim.bags.cdr`), do not import the bag reader and writer (mcap, rosbags.rosbag2,
YAML): about 0.1 s of CPU less at every node's start.
"""
from __future__ import annotations

_TYPESTORE = []


def typestore():
    """rosbags' ROS 2 Jazzy typestore (standard messages), created once."""
    if not _TYPESTORE:
        from rosbags.typesys import Stores, get_typestore

        _TYPESTORE.append(get_typestore(Stores.ROS2_JAZZY))
    return _TYPESTORE[0]
