"""Reads an lfd MCAP log with the PyPI `mcap` package and checks channels,
schemas, metadata and message counts against what the Rust reader saw
(expected JSON written by tests/python_interop.rs).

Usage: read_log.py LOG.mcap EXPECTED.json"""

import json
import struct
import sys
from collections import Counter


def fail(msg):
    print(f"FAIL: {msg}", file=sys.stderr)
    sys.exit(1)


def main():
    log_path, expected_path = sys.argv[1:3]
    expected = json.load(open(expected_path))
    from mcap.reader import make_reader

    with open(log_path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        if summary is None:
            fail("no summary section")
        channels = {c.topic: c for c in summary.channels.values()}
        for topic, want in expected["channels"].items():
            ch = channels.get(topic)
            if ch is None:
                fail(f"channel {topic} missing (have {sorted(channels)})")
            schema = summary.schemas.get(ch.schema_id)
            if schema is None:
                fail(f"channel {topic} has no schema")
            if ch.message_encoding != want["message_encoding"] or schema.name != want["schema_name"] or schema.encoding != want["schema_encoding"]:
                fail(f"{topic}: {ch.message_encoding} {schema.name} {schema.encoding} != {want}")
            if schema.encoding == "jsonschema":
                json.loads(schema.data)
            elif not schema.data:
                fail(f"{topic}: empty schema data")
        counts = Counter()
        can_ids = Counter()
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] += 1
            if channel.message_encoding == "json":
                json.loads(message.data)
            elif channel.topic in ("/can/rx", "/can/tx"):
                if len(message.data) != 16:
                    fail(f"CAN record of {len(message.data)} bytes")
                (can_id,) = struct.unpack_from("<I", message.data, 4)
                can_ids[can_id] += 1
        got = {t: counts.get(t, 0) for t in expected["counts"]}
        if got != expected["counts"]:
            fail(f"message counts {got} != {expected['counts']}")
        if can_ids.get(0x407, 0) != expected["command_echo_frames"]:
            fail(f"0x407 frames {can_ids.get(0x407, 0)} != {expected['command_echo_frames']}")
    with open(log_path, "rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    lfd = meta.get("lfd")
    if lfd is None or lfd.get("profile_name") != expected["profile_name"] or "profile_toml" not in lfd:
        fail(f"lfd metadata {lfd}")
    import mcap

    print(f"mcap {getattr(mcap, '__version__', '?')}: {sum(counts.values())} messages on {len(channels)} channels, schemas, metadata: ok")


if __name__ == "__main__":
    main()
