#!/usr/bin/env python3
"""Decodes every message of an MCAP bag with the schema stored in it, using the third-party
`mcap` + `mcap-ros2-support` packages (an independent reader of what sononav wrote).
Prints a count per topic and exits 1 if any message does not decode, or if a topic named
after `--require` has no message.

    mcap_decode_all.py BAG.mcap [--require /tf /viz/markers …]"""
import sys
from collections import Counter

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

counts, failures = Counter(), Counter()
factory = DecoderFactory()
decoders = {}
args = sys.argv[1:]
required = args[args.index("--require") + 1:] if "--require" in args else []
with open(args[0], "rb") as f:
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
missing = [t for t in required if counts[t] == 0]
for t in missing:
    print(f"{t}: required but absent", file=sys.stderr)
sys.exit(1 if failures or missing else 0)
