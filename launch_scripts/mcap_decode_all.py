#!/usr/bin/env python3
"""Decodes every message of an MCAP bag with the schema stored in it, using the third-party
`mcap` + `mcap-ros2-support` packages (an independent reader of what sononav wrote).
Prints a count per topic and exits 1 if any message does not decode."""
import sys
from collections import Counter

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

counts, failures = Counter(), Counter()
factory = DecoderFactory()
decoders = {}
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    for schema, channel, message in reader.iter_messages():
        key = channel.id
        if key not in decoders:
            decoders[key] = factory.decoder_for(channel.message_encoding, schema)
        try:
            decoders[key](message.data)
            counts[channel.topic] += 1
        except Exception as e:  # noqa: BLE001 — report and count every kind of failure
            if failures[channel.topic] == 0:
                print(f"{channel.topic}: {schema.name if schema else '?'}: {e}", file=sys.stderr)
            failures[channel.topic] += 1
for topic in sorted(set(counts) | set(failures)):
    print(f"{topic}: {counts[topic]} decoded, {failures[topic]} failed")
sys.exit(1 if failures else 0)
