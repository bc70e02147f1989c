"""A plain Cyclone DDS participant (the `cyclonedds` Python binding) speaking ROS 2's wire
conventions (topic `rt/<name>`, type `<pkg>::msg::dds_::<Type>_`, rmw's QoS), used by
tests/tests/dds_peers.rs as an outside peer of the sononav nodes. Loopback only: the
interface 127.0.0.1, no multicast, unicast peers on 127.0.0.1.

  peer.py DOMAIN watch SECONDS X Y Z QX QY QZ QW
      subscribes /us/image_raw and /probe/pose, checks every field, publishes the target pose
      once a pose arrived, prints a summary after SECONDS, then reports when the writers go
  peer.py DOMAIN talk TOPIC WIDTH HEIGHT RATE_HZ SECONDS READERS
      once READERS readers matched (at most 20 s), publishes mono8 images
      frame_id "probe_<seq>", pixel i = (7 i + 13 seq) mod 251
  peer.py DOMAIN listen TOPIC SECONDS
      subscribes images, checks those pixels, and reports the latency stamp -> arrival

Output: one JSON object per line on stdout, as the Fast DDS peer's.
"""

import json
import math
import os
import sys
import threading
import time

# Loopback only, before the binding loads the library. PEER_SOCKET_BUFFER (bytes) asks for a
# larger receive buffer than Cyclone's default, for large fragmented images.
_BUFFER = os.environ.get("PEER_SOCKET_BUFFER")
os.environ["CYCLONEDDS_URI"] = (
    "<CycloneDDS><Domain id='any'><General><Interfaces>"
    "<NetworkInterface address='127.0.0.1'/></Interfaces>"
    "<AllowMulticast>false</AllowMulticast></General>"
    + (f"<Internal><SocketReceiveBufferSize min='{_BUFFER}B'/></Internal>" if _BUFFER else "")
    + "<Discovery><ParticipantIndex>auto</ParticipantIndex>"
    "<MaxAutoParticipantIndex>40</MaxAutoParticipantIndex>"
    "<Peers><Peer address='127.0.0.1'/></Peers></Discovery></Domain></CycloneDDS>"
)

import numpy as np  # noqa: E402
from cyclonedds.core import Listener, Qos, Policy  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from ros_types import Header_, Image_, Point_, Pose_, PoseStamped_, Quaternion_, Time_  # noqa: E402

OUT = threading.Lock()


def emit(obj):
    with OUT:
        sys.stdout.write(json.dumps(obj) + "\n")
        sys.stdout.flush()


def now_ns():
    return time.time_ns()


def stamp_ns(t):
    return t.sec * 1_000_000_000 + t.nanosec


def stamp(ns):
    return Time_(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def qos(reliable, depth):
    kind = Policy.Reliability.Reliable(duration(seconds=1)) if reliable else Policy.Reliability.BestEffort
    return Qos(kind, Policy.Durability.Volatile, Policy.History.KeepLast(depth))


_BASE = {}


def pattern(n, seq):
    if n not in _BASE:
        _BASE[n] = (np.arange(n, dtype=np.uint64) * 7 % 251).astype(np.uint16)
    return ((_BASE[n] + seq * 13 % 251) % 251).astype(np.uint8)


def latency(ms):
    if not ms:
        return None
    s = sorted(ms)
    q = lambda p: s[min(len(s) - 1, int(p * (len(s) - 1) + 0.5))]  # noqa: E731
    return {"p50": q(0.5), "p99": q(0.99), "max": s[-1], "n": len(s)}


class Watch(Listener):
    """Counts matches and notes when the last matched writer went away."""

    def __init__(self, name):
        # Passed by name: the binding only sees methods its direct subclass overrides.
        super().__init__(on_subscription_matched=self._matched)
        self.name = name
        self.gone_ns = 0

    def _matched(self, reader, status):
        if status.current_count == 0 and status.current_count_change < 0:
            self.gone_ns = now_ns()
            emit({"event": "unmatched", "topic": self.name, "t_ns": self.gone_ns})


class ImageCheck(Watch):
    def __init__(self, name, want_size=None, want_frame=None, verify_pixels=False):
        super().__init__(name)
        self.lock = threading.Lock()
        self.n, self.first, self.last = 0, 0, 0
        self.errors, self.lat = [], []
        self.want_size, self.want_frame, self.verify_pixels = want_size, want_frame, verify_pixels

    def on_data_available(self, reader):
        for m in reader.take(N=100):
            if not isinstance(m, Image_):
                continue
            arrival = now_ns()
            s = stamp_ns(m.header.stamp)
            e = []
            if m.encoding != "mono8":
                e.append(f"encoding {m.encoding}")
            if self.want_size and (m.width, m.height) != self.want_size:
                e.append(f"size {m.width}x{m.height}")
            if m.step != m.width:
                e.append(f"step {m.step} for width {m.width}")
            if len(m.data) != m.step * m.height:
                e.append(f"data {len(m.data)} bytes")
            if m.is_bigendian != 0:
                e.append("is_bigendian")
            if self.want_frame and m.header.frame_id != self.want_frame:
                e.append(f"frame_id {m.header.frame_id}")
            if self.n and s <= self.last:
                e.append("stamp not increasing")
            if s <= 0 or abs(arrival - s) > 5_000_000_000:
                e.append(f"stamp {s} far from now")
            if self.verify_pixels:
                if not m.header.frame_id.startswith("probe_"):
                    e.append(f"frame_id {m.header.frame_id}")
                else:
                    seq = int(m.header.frame_id[6:])
                    got = np.frombuffer(bytes(m.data), dtype=np.uint8)
                    if not np.array_equal(got, pattern(len(got), seq)):
                        e.append(f"pixels of frame {seq}")
            with self.lock:
                self.lat.append((arrival - s) / 1e6)
                if e:
                    self.errors.append("; ".join(e))
                if self.n == 0:
                    self.first = s
                self.last = s
                self.n += 1

    def summary(self):
        with self.lock:
            rate = (self.n - 1) / ((self.last - self.first) / 1e9) if self.n > 1 else 0.0
            return {
                "images": self.n,
                "rate_hz": rate,
                "image_errors": self.errors[:10],
                "image_error_count": len(self.errors),
                "latency_ms": latency(self.lat),
            }


class PoseCheck(Watch):
    def __init__(self, name, target):
        super().__init__(name)
        self.lock = threading.Lock()
        self.n, self.errors, self.target, self.reached = 0, [], target, False

    def on_data_available(self, reader):
        for m in reader.take(N=100):
            if not isinstance(m, PoseStamped_):
                continue
            p, q = m.pose.position, m.pose.orientation
            t = self.target
            e = []
            if m.header.frame_id != "lbr_link_0":
                e.append(f"frame_id {m.header.frame_id}")
            norm = math.sqrt(q.x**2 + q.y**2 + q.z**2 + q.w**2)
            if abs(norm - 1.0) > 1e-9:
                e.append(f"quaternion norm {norm}")
            if not all(math.isfinite(v) for v in (p.x, p.y, p.z)):
                e.append("position not finite")
            d = math.dist((p.x, p.y, p.z), t[:3])
            dot = abs(q.x * t[3] + q.y * t[4] + q.z * t[5] + q.w * t[6])
            with self.lock:
                if e:
                    self.errors.append("; ".join(e))
                if d < 1e-6 and dot > 1 - 1e-9:
                    self.reached = True
                self.n += 1

    def summary(self):
        with self.lock:
            return {
                "poses": self.n,
                "pose_errors": self.errors[:10],
                "pose_error_count": len(self.errors),
                "reached_target": self.reached,
            }


def watch(dp, seconds, target):
    images = ImageCheck("/us/image_raw", want_size=(150, 150), want_frame="probe")
    poses = PoseCheck("/probe/pose", target)
    # The readers live as long as their names do: keep them.
    readers = [
        DataReader(dp, Topic(dp, "rt/us/image_raw", Image_), qos=qos(False, 5), listener=images),
        DataReader(dp, Topic(dp, "rt/probe/pose", PoseStamped_), qos=qos(True, 10), listener=poses),
    ]
    writer = DataWriter(dp, Topic(dp, "rt/probe/target_pose", PoseStamped_), qos=qos(True, 10))
    # The window opens once both streams flow: discovery can take a few seconds on a loaded
    # machine, and that is not what is measured.
    start = time.monotonic()
    while time.monotonic() - start < 30 and not (images.n > 0 and poses.n > 0):
        time.sleep(0.01)
    flowing_after = time.monotonic() - start
    t0, sent = time.monotonic(), False
    while time.monotonic() - t0 < seconds:
        if not sent and poses.n > 0 and writer.get_publication_matched_status().current_count > 0:
            pose = Pose_(Point_(*target[:3]), Quaternion_(*target[3:]))
            writer.write(PoseStamped_(Header_(stamp(now_ns()), "lbr_link_0"), pose))
            sent = True
        time.sleep(0.01)
    emit({"event": "summary", **images.summary(), **poses.summary(), "target_sent": sent, "flowing_after_s": flowing_after})
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (images.gone_ns and poses.gone_ns):
        time.sleep(0.01)
    time.sleep(0.2)
    emit({"event": "done"})
    del readers


def talk(dp, topic, width, height, rate, seconds, readers):
    writer = DataWriter(dp, Topic(dp, "rt" + topic, Image_), qos=qos(False, 5))
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and writer.get_publication_matched_status().current_count < readers:
        time.sleep(0.01)
    time.sleep(0.5)
    frames = int(rate * seconds)
    t0 = time.monotonic()
    for seq in range(frames):
        delay = t0 + seq / rate - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        data = pattern(width * height, seq).tobytes()
        header = Header_(stamp(now_ns()), f"probe_{seq}")
        writer.write(Image_(header, height, width, "mono8", 0, width, data))
    time.sleep(0.5)
    emit({"event": "sent", "frames": frames})


def listen(dp, topic, seconds):
    images = ImageCheck(topic, verify_pixels=True)
    reader = DataReader(dp, Topic(dp, "rt" + topic, Image_), qos=qos(False, 5), listener=images)
    emit({"event": "ready"})
    time.sleep(seconds)
    emit({"event": "summary", **images.summary()})
    del reader


def main(argv):
    if len(argv) < 3:
        print("usage: peer.py DOMAIN watch|talk|listen ...", file=sys.stderr)
        return 2
    dp = DomainParticipant(int(argv[1]))
    cmd, rest = argv[2], argv[3:]
    if cmd == "watch" and len(rest) == 8:
        watch(dp, float(rest[0]), [float(v) for v in rest[1:]])
    elif cmd == "talk" and len(rest) == 6:
        talk(dp, rest[0], int(rest[1]), int(rest[2]), float(rest[3]), float(rest[4]), int(rest[5]))
    elif cmd == "listen" and len(rest) == 2:
        listen(dp, rest[0], float(rest[1]))
    else:
        print(f"peer.py: bad arguments for {cmd}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
