"""Rescuing the bag of a run that died before it closed the bag (no metadata.yaml, no MCAP summary)."""
from __future__ import annotations

import logging
from pathlib import Path

from rosbags.interfaces import QosDurability, QosReliability

from .layout import BagError
from .writer import BagSummary, BagWriter, TopicSpec

log = logging.getLogger(__name__)


def recover_bag(path: str | Path, output: str | Path | None = None) -> BagSummary:
    """Rescue an unclosed bag (process killed, no metadata.yaml or MCAP summary) into a new, closed bag.

    Reads the MCAP file record by record (chunk checksums checked) up to the first incomplete or corrupt
    record and writes every complete message to ``output`` (default ``<path>_recovered``) with the same
    topics, types and QoS. The original is left untouched.
    """
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader
    from rosbags.rosbag2.metadata import parse_qos

    src = Path(path)
    files = sorted(src.glob("*.mcap")) if src.is_dir() else [src]
    if not files or not files[0].is_file():
        raise BagError(f"recover_bag: no .mcap file in {src}")
    dst = Path(output) if output is not None else src.with_name(src.name + "_recovered")
    schemas: dict[int, str] = {}
    channels: dict[int, TopicSpec] = {}
    messages: list[tuple[int, int, bytes]] = []
    stopped = ""
    with files[0].open("rb") as f:
        try:
            for rec in StreamReader(f, validate_crcs=True).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec.name
                elif isinstance(rec, Channel):
                    qos = parse_qos(rec.metadata.get("offered_qos_profiles", ""))
                    q = qos[0] if qos else None
                    channels[rec.id] = TopicSpec(
                        rec.topic, schemas.get(rec.schema_id, ""),
                        "best_effort" if q is not None and q.reliability == QosReliability.BEST_EFFORT else "reliable",
                        "transient_local" if q is not None and q.durability == QosDurability.TRANSIENT_LOCAL
                        else "volatile",
                        int(q.depth) if q is not None and q.depth else 10)
                elif isinstance(rec, Message):
                    messages.append((rec.channel_id, rec.log_time, bytes(rec.data)))
        except Exception as exc:  # the end of what was flushed: truncated or torn record
            stopped = f"{type(exc).__name__}: {exc}"
    if not channels:
        raise BagError(f"recover_bag: {files[0]} holds no complete channel record ({stopped or 'empty'}); "
                       f"nothing to recover")
    size = sum(len(m[2]) for m in messages) + 1
    with BagWriter(dst, list(channels.values()), custom_data={"recovered_from": str(files[0])},
                   max_queue_bytes=size) as w:
        for cid, stamp, data in messages:
            if cid in channels:
                w.put(channels[cid].name, stamp, data)
    summary = w.close()
    log.info("recovered %d messages from %s into %s (%s)", summary.message_count, files[0], dst,
             stopped or "file complete")
    return summary
