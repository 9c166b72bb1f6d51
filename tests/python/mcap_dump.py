"""Independent reader for dovsg's bags: decodes every message of an MCAP file with
mcap_ros2.reader.read_ros2_messages (Foxglove's Python MCAP + ROS 2 support) and prints one
JSON document: {"messages": [{"topic", "type", "log_time", "msg"}], "schemas": {...}}.

Usage: python3 mcap_dump.py FILE
"""
import array
import json
import sys

from mcap.reader import make_reader
from mcap_ros2.reader import read_ros2_messages


def plain(v):
    if isinstance(v, (bytes, bytearray, memoryview)):
        return list(bytes(v))
    if isinstance(v, array.array):
        return list(v)
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    if hasattr(v, "__slots__"):
        return {k: plain(getattr(v, k)) for k in v.__slots__}
    if hasattr(v, "tolist"):
        return v.tolist()
    return v


def main(path):
    out = []
    for m in read_ros2_messages(path):
        out.append(
            {
                "topic": m.channel.topic,
                "type": m.schema.name,
                "log_time": m.log_time_ns,
                "msg": plain(m.ros_msg),
            }
        )
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        header = reader.get_header()
        schemas = {s.name: s.encoding for s in summary.schemas.values()}
        channels = {
            c.topic: {"message_encoding": c.message_encoding, "metadata": dict(c.metadata)}
            for c in summary.channels.values()
        }
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    json.dump(
        {
            "profile": header.profile,
            "messages": out,
            "schemas": schemas,
            "channels": channels,
            "metadata": metadata,
        },
        sys.stdout,
    )


if __name__ == "__main__":
    main(sys.argv[1])
