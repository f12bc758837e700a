"""Recorded runs: rosbag2 bags with MCAP storage, written and read with the ``rosbags`` library.

- :mod:`.layout`: what a bag is (format, typestore, :class:`BagError`, :func:`default_bag_path`).
- :mod:`.writer`: :class:`BagWriter` (queue + writer thread, never blocks the caller), :class:`TopicSpec`.
- :mod:`.reader`: :func:`open_bag`, :func:`read_messages`, :func:`message_counts` (checked reading).
- :mod:`.recovery`: :func:`recover_bag` (the bag of a run that died before closing it).
- :mod:`.recorder`: the rclpy ``Recorder`` node (``python -m avr_nodes.bags.recorder``).
- :mod:`.recorded`: a bag's episodes as replay needs them; :mod:`.replay`: the ``replay`` command.

This package's namespace (the modules above but the last three) is ROS-free: importing it imports
neither rclpy nor message packages.
"""
from .layout import BAG_VERSION, DEFAULT_RUNS_DIR, STORAGE_ID, TYPESTORE, BagError, default_bag_path, typestore
from .reader import BagInfo, BagMessage, BagTopic, check_topics, message_counts, open_bag, read_messages
from .recovery import recover_bag
from .writer import DEFAULT_FLUSH_INTERVAL, DEFAULT_MAX_QUEUE_BYTES, BagSummary, BagWriter, TopicSpec

__all__ = [
    "BAG_VERSION", "DEFAULT_FLUSH_INTERVAL", "DEFAULT_MAX_QUEUE_BYTES", "DEFAULT_RUNS_DIR", "STORAGE_ID", "TYPESTORE",
    "BagError", "BagInfo", "BagMessage", "BagSummary", "BagTopic", "BagWriter", "TopicSpec", "check_topics",
    "default_bag_path", "message_counts", "open_bag", "read_messages", "recover_bag", "typestore",
]
