#!/usr/bin/env python3
"""Reads an MCAP bag with the third-party `mcap` + `mcap-ros2-support` packages and prints
one line per message: topic, log time, and decoded fields (stamp, frame, size or position).
Used by the bag tests as an independent reader."""
import sys

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

with open(sys.argv[1], "rb") as f:
    reader = make_reader(f, decoder_factories=[DecoderFactory()])
    header = reader.get_header()
    print(f"profile {header.profile}")
    for meta in reader.iter_metadata():
        print(f"metadata {meta.name} {sorted(meta.metadata)}")
    for schema, channel, message, msg in reader.iter_decoded_messages():
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if hasattr(msg, "width"):
            extra = f"{msg.width}x{msg.height} {msg.encoding} {sum(msg.data) % 65536}"
        elif hasattr(msg, "pose"):
            extra = f"{msg.pose.position.x} {msg.pose.orientation.w}"
        else:
            extra = " ".join(f"{v:.6f}" for v in getattr(msg, "means", []))
        print(f"msg {channel.topic} {schema.name} {message.log_time} {stamp} {msg.header.frame_id} {extra}")
