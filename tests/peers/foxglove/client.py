#!/usr/bin/env python3
"""An independent Foxglove WebSocket client (protocol foxglove.sdk.v1, as the Foxglove app
speaks it): the `websockets` package for the socket, `mcap-ros2-support` to decode each message
with the schema the server advertised. Prints one JSON line per event:

    {"event": "advertised", "channels": [{topic, encoding, schemaName, schemaEncoding}, ...]}
    {"event": "summary", "topics": {topic: {n, errors, first, last, log_time_ns: [first, last]}},
     "advertised": [{topic, encoding, schemaName, schemaEncoding}, ...]}

    client.py URL --topics /us/image /tf [--count N] [--timeout S] [--all] [--total N]

It subscribes to the named topics once they are advertised (with --all, to every channel), and
ends when each has N decoded messages (or --total in all), or at the timeout. Decoded messages are reported as
plain JSON (byte arrays as their length), so that the caller checks the fields."""
import argparse
import asyncio
import json
import struct
import sys
import time

import websockets
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory

MESSAGE_DATA = 0x01


def emit(obj):
    print(json.dumps(obj), flush=True)


def plain(v, depth=0):
    """A decoded ROS 2 message as JSON: fields by name, bytes and long numeric arrays as sizes."""
    if isinstance(v, (bytes, bytearray, memoryview)):
        return {"bytes": len(v)}
    if isinstance(v, (list, tuple)):
        if len(v) > 16 and all(isinstance(x, (int, float)) for x in v):
            return {"numbers": len(v)}
        return [plain(x, depth + 1) for x in v]
    if hasattr(v, "__slots__") or hasattr(v, "__dict__"):
        names = getattr(v, "__slots__", None) or list(vars(v))
        return {n: plain(getattr(v, n), depth + 1) for n in names if not n.startswith("_")}
    if isinstance(v, float) and v != v:
        return "nan"
    return v


async def run(url, topics, count, timeout, subscribe_all, total):
    factory = DecoderFactory()
    channels, decoders, subs, stats = {}, {}, {}, {}
    deadline = time.monotonic() + timeout
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None) as ws:
        next_sub = 1
        advertised_reported = False
        while time.monotonic() < deadline:
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=max(0.01, deadline - time.monotonic()))
            except (asyncio.TimeoutError, websockets.ConnectionClosed):
                break
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "advertise":
                    new = []
                    for ch in msg["channels"]:
                        channels[ch["id"]] = ch
                        if subscribe_all or ch["topic"] in topics:
                            schema = Schema(id=ch["id"], name=ch["schemaName"],
                                            encoding=ch.get("schemaEncoding", ""), data=ch["schema"].encode())
                            try:
                                decoders[ch["id"]] = factory.decoder_for(ch["encoding"], schema)
                            except Exception as e:  # noqa: BLE001 — a schema that does not parse is a finding
                                stats.setdefault(ch["topic"], {"n": 0, "errors": []})["errors"].append(f"schema: {e}")
                                continue
                            subs[next_sub] = ch["id"]
                            new.append({"id": next_sub, "channelId": ch["id"]})
                            next_sub += 1
                    if new:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                    have = {c["topic"] for c in channels.values()}
                    if not advertised_reported and all(t in have for t in topics):
                        advertised_reported = True
                        emit({"event": "advertised", "channels": [
                            {k: c.get(k) for k in ("topic", "encoding", "schemaName", "schemaEncoding")}
                            for c in channels.values()]})
                continue
            if not frame or frame[0] != MESSAGE_DATA:
                continue
            sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
            ch = channels[subs[sub_id]]
            s = stats.setdefault(ch["topic"], {"n": 0, "errors": []})
            try:
                decoded = plain(decoders[subs[sub_id]](frame[13:]))
            except Exception as e:  # noqa: BLE001 — count every kind of decoding failure
                s["errors"].append(str(e))
                continue
            s["n"] += 1
            s.setdefault("first", decoded)
            s["last"] = decoded
            s.setdefault("log_time_ns", [log_time, log_time])[1] = log_time
            if topics and all(stats.get(t, {}).get("n", 0) >= count for t in topics):
                break
            if total and sum(v["n"] for v in stats.values()) >= total:
                break
    emit({"event": "summary", "topics": stats, "advertised": sorted(
        ({k: c.get(k) for k in ("topic", "encoding", "schemaName", "schemaEncoding")} for c in channels.values()),
        key=lambda c: c["topic"])})


def main():
    p = argparse.ArgumentParser()
    p.add_argument("url")
    p.add_argument("--topics", nargs="*", default=[])
    p.add_argument("--count", type=int, default=5)
    p.add_argument("--timeout", type=float, default=60)
    p.add_argument("--all", action="store_true")
    p.add_argument("--total", type=int, default=0, help="end after this many messages in all")
    a = p.parse_args()
    asyncio.run(run(a.url, a.topics, a.count, a.timeout, a.all, a.total))
    return 0


if __name__ == "__main__":
    sys.exit(main())
