"""Writes an MCAP log with lz4-compressed chunks using the PyPI `mcap`
writer (a foreign writer: not our code), following our conventions: CAN
frames on /can/rx and /can/tx as 16-byte records (schemas/can-frame.md), a
JSON channel, and the `lfd.interfaces` metadata record. Used by
tests/lz4_chunks.rs, which checks that every lfd reader takes it.

Usage: python3 write_lz4_with_python.py OUT.mcap FRAMES
Prints a JSON summary of what it wrote.
"""

import json
import struct
import sys

from mcap.writer import CompressionType, Writer

T0 = 1_700_000_000_000_000_000


def frame_record(iface, can_id, data):
    """iface u8, flags u8, len u8, reserved u8, id u32 LE, 8 data bytes."""
    return struct.pack("<BBBBI", iface, 0, len(data), 0, can_id) + data.ljust(8, b"\0")


def main(path, frames):
    counts = {"/can/rx": 0, "/can/tx": 0, "/notes": 0}
    with open(path, "wb") as f:
        # Small chunks, so the log holds many lz4 chunks.
        writer = Writer(f, chunk_size=4096, compression=CompressionType.LZ4)
        writer.start(profile="lfd", library="mcap-python lz4 conformance")
        writer.add_metadata("lfd.interfaces", {"0": "can0"})
        can_schema = writer.register_schema("lfd.CanFrame", "lfd-can-frame-v1", b"see can-frame.md")
        rx = writer.register_channel("/can/rx", "lfd-can-frame-v1", can_schema)
        tx = writer.register_channel("/can/tx", "lfd-can-frame-v1", can_schema)
        notes = writer.register_channel("/notes", "json", 0)
        for i in range(frames):
            t = T0 + i * 1_000_000
            data = struct.pack(">I", i) + bytes([i % 251])
            if i % 10 == 9:
                writer.add_message(tx, t, frame_record(0, 0x413, data), t, i)
                counts["/can/tx"] += 1
            else:
                writer.add_message(rx, t, frame_record(0, 0x400 + i % 8, data), t, i)
                counts["/can/rx"] += 1
            if i % 500 == 0:
                writer.add_message(notes, t, json.dumps({"i": i}).encode(), t, i)
                counts["/notes"] += 1
        writer.finish()
    print(json.dumps({"counts": counts}))


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]))
