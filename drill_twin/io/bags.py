"""Bags of numeric time series: read, inspect, write and repair. No rclpy here.

Reads:

* rosbag2 directories (``metadata.yaml`` + storage files), MCAP or sqlite3 storage,
  including official rosbag2 bags whose QoS text differs between ``metadata.yaml`` and
  the ``.db3`` (a count that disagrees with ``metadata.yaml`` is a warning);
* bare ROS 2 ``.mcap`` and ``.db3`` files;
* ROS 1 ``.bag`` files;
* a rosbag2 MCAP directory whose ``metadata.yaml`` was never written (recorder killed),
  MCAP files truncated mid-chunk (read up to the damage), and closed MCAP files with a
  damaged chunk (that chunk skipped by the summary's chunk index); see
  :attr:`BagInfo.damage`.

The seams: :mod:`.bagmodel` (records, topic matching), :mod:`.bagformats` (which format
a path is, the :class:`~drill_twin.io.bagformats.BagReader` protocol and the table of
readers), :mod:`.bagread` (series, raw messages, info), :mod:`.bagwrite`,
:mod:`.bagrepair`. This module gathers their public names.

Topic names: a requested name matches a bag topic exactly, or up to the leading ``/``
(``dmm/tob`` matches ``/dmm/tob``), or, for a relative name, as the unique suffix of a
namespaced topic (``dmm/tob`` matches ``/rig1/dmm/tob``). Every failure is a
:class:`~drill_twin.errors.BagError` with a message that says what was found.
"""

from __future__ import annotations

from .bagformats import FORMATS, READERS, BagReader, locate
from .bagmodel import BagInfo, FloatSeries, RawMessages, RawTopic, RepairResult, TopicInfo, match_topic
from .bagread import bag_info, format_info, read_float_series, read_raw
from .bagrepair import repair_bag
from .bagwrite import WRITERS, write_float_bag, write_float_bag1, write_float_mcap, write_series

__all__ = [
    "FloatSeries",
    "TopicInfo",
    "BagInfo",
    "RepairResult",
    "read_float_series",
    "bag_info",
    "format_info",
    "write_float_bag",
    "write_float_mcap",
    "write_float_bag1",
    "WRITERS",
    "write_series",
    "repair_bag",
    "match_topic",
    "read_raw",
    "RawTopic",
    "RawMessages",
    "FORMATS",
    "READERS",
    "BagReader",
    "locate",
]
