"""rosbag2 bags in MCAP: a writer, a reader, a recovery tool and ``bag info``; the recorder
and the replay nodes that use them.

The bag files need no ROS (``from pam_arm_bag import BagReader, BagWriter, BagError,
reindex, info``); only :mod:`pam_arm_bag.recorder` and :mod:`pam_arm_bag.replay` import
rclpy. Laid out as rosbags' ``rosbag2`` package and ``mcap``'s are:

- :mod:`~pam_arm_bag.errors`: :class:`BagError` and a subclass per cause;
- :mod:`~pam_arm_bag.writer`: :class:`BagWriter`, and what a bag written here holds;
- :mod:`~pam_arm_bag.reader`: :class:`BagReader` and the :class:`BagMessage` it yields;
- :mod:`~pam_arm_bag.reindex`: :func:`reindex`, a bag made readable after a crash;
- :mod:`~pam_arm_bag.info`: :func:`info`, the ``pam-arm bag info`` text;
- :mod:`~pam_arm_bag.metadata`: ``metadata.yaml`` and rosbag2's YAML layout;
- :mod:`~pam_arm_bag.parameters`: node parameter snapshots as MCAP metadata records;
- :mod:`~pam_arm_bag.mcap_files`: one MCAP file: created, finished, summarized, salvaged;

and on the ROS side:

- :mod:`~pam_arm_bag.recorder`: the recorder node (``pam-arm-record``), with
  :mod:`~pam_arm_bag.peer_parameters` for the other nodes' parameters;
- :mod:`~pam_arm_bag.replay`: the replay node (``pam-arm-replay``), with
  :mod:`~pam_arm_bag.playback` for its timing.

The rclpy side of QoS and message classes, which a live bridge needs too, is in
:mod:`pam_arm_common.ros.qos` and :mod:`pam_arm_common.ros.messages`.
"""

from pam_arm_bag.errors import (
    BagError,
    BagExistsError,
    BagNotFoundError,
    CorruptBagError,
    EmptyBagError,
    NotMcapError,
    TruncatedBagError,
    WrongProfileError,
)
from pam_arm_bag.info import info
from pam_arm_bag.metadata import METADATA_VERSION, TopicInfo
from pam_arm_bag.parameters import PARAMETERS_RECORD, ParameterSnapshot
from pam_arm_bag.reader import BagMessage, BagReader
from pam_arm_bag.reindex import ReindexResult, reindex
from pam_arm_bag.writer import BagWriter
from pam_arm_common.qos import Qos

__all__ = [
    "BagError", "BagNotFoundError", "BagExistsError", "EmptyBagError", "NotMcapError",
    "TruncatedBagError", "WrongProfileError", "CorruptBagError",
    "BagWriter", "BagReader", "BagMessage", "ParameterSnapshot", "TopicInfo", "Qos",
    "reindex", "ReindexResult", "info", "PARAMETERS_RECORD", "METADATA_VERSION",
]
