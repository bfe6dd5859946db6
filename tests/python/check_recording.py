"""Lists what Foxglove would see in an egomap recording, with the Python `mcap` reader and
`mcap-protobuf-support` only: `channel TOPIC SCHEMA COUNT` per channel (every message decoded
with the file's own schema), `metadata NAME KEY...` per metadata record and `version V`.

Usage: check_recording.py RECORDING.mcap
"""

import sys
from collections import Counter

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


def main():
    counts = Counter()
    with open(sys.argv[1], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert decoded.DESCRIPTOR.full_name == schema.name, (channel.topic, schema.name)
            counts[channel.topic] += 1
        for topic in sorted(schemas):
            print("channel", topic, schemas[topic], counts[topic])
        for record in reader.iter_metadata():
            print("metadata", record.name, " ".join(sorted(record.metadata)))
            if "version" in record.metadata:
                print("version", record.metadata["version"])


if __name__ == "__main__":
    main()
