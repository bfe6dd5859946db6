"""Decodes every message of every channel of an egomap MCAP recording with the Python `mcap`
reader and `mcap-protobuf-support` (schemas from the file's FileDescriptorSet only, as Foxglove
does). Prints `topic schema count` per channel and a line about the first scan. Fails on any
channel that is not protobuf or any message that does not decode.

Usage: check_mcap.py RECORDING.mcap
"""

import sys
from collections import Counter

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


def main():
    counts = Counter()
    schemas = {}
    first_scan = None
    with open(sys.argv[1], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert channel.message_encoding == "protobuf", channel
            assert schema.encoding == "protobuf", schema.name
            schemas[channel.topic] = schema.name
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert decoded.DESCRIPTOR.full_name == schema.name, (decoded, schema.name)
            # Re-encoding must give the same bytes: every field was understood.
            assert decoded.SerializeToString() == message.data, channel.topic
            counts[channel.topic] += 1
            if schema.name == "egomap.v1.Scan" and first_scan is None:
                first_scan = decoded
    for topic in sorted(schemas):
        print(topic, schemas[topic], counts[topic])
    if first_scan is not None:
        n = len(first_scan.points_xyz) // 3
        print(f"first scan seq {first_scan.seq} points {n} x0 {first_scan.points_xyz[0]:.6f}")


if __name__ == "__main__":
    main()
