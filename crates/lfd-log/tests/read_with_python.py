"""Reads an lfd log with the PyPI `mcap` package, independently of our Rust
reader, and prints a JSON summary: message counts per topic, the decoded CAN
frames (per the 16-byte layout of schemas/can-frame.md), the JSON messages,
metadata and attachments. Used by tests/python_mcap.rs.

Usage: python3 read_with_python.py LOG.mcap
"""

import json
import struct
import sys

from mcap.reader import make_reader


def main(path):
    counts = {}
    frames = []
    json_messages = []
    schemas = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if schema is not None:
                schemas[channel.topic] = [schema.name, schema.encoding]
            if channel.message_encoding == "lfd-can-frame-v1":
                iface, flags, length, reserved, can_id = struct.unpack_from("<BBBBI", message.data, 0)
                assert len(message.data) == 16, len(message.data)
                assert flags == 0 and reserved == 0
                data = message.data[8 : 8 + length].hex().upper()
                frames.append([channel.topic, iface, can_id, data, message.log_time])
            elif channel.message_encoding == "json":
                json_messages.append([channel.topic, message.log_time, json.loads(message.data)])
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = [[a.name, a.media_type, len(a.data)] for a in reader.iter_attachments()]
    print(
        json.dumps(
            {
                "counts": counts,
                "frames": frames,
                "json": json_messages,
                "schemas": schemas,
                "metadata": metadata,
                "attachments": attachments,
                "statistics_message_count": summary.statistics.message_count if summary else None,
            }
        )
    )


if __name__ == "__main__":
    main(sys.argv[1])
