"""Writes the hand-made seeds of the fuzz corpora (the others are the project's own files, listed
in the Makefile's `fuzz` target): small CDR messages, a sweep, events and series. Run from this
folder: `python3 make.py`. Its outputs are committed, with two seeds it does not make: `event_json/`
holds the shortest event of each kind in recordings/small/run.mcap, and `map_file/demo.t4d` is
the map of `twin demo --days 1 --rays 200` with `[map] resolution = 1.0`."""
import json, os, struct


def out(target, name, data):
    os.makedirs(target, exist_ok=True)
    with open(os.path.join(target, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


class Cdr:
    """Little-endian plain CDR, aligned from the end of the 4-byte encapsulation header."""

    def __init__(self):
        self.b = bytearray()

    def align(self, n):
        while len(self.b) % n:
            self.b.append(0)

    def u8(self, v):
        self.b += struct.pack("<B", v)

    def u32(self, v):
        self.align(4)
        self.b += struct.pack("<I", v)

    def i32(self, v):
        self.align(4)
        self.b += struct.pack("<i", v)

    def f64(self, v):
        self.align(8)
        self.b += struct.pack("<d", v)

    def string(self, s):
        e = s.encode() + b"\0"
        self.u32(len(e))
        self.b += e

    def bytes(self, d):
        self.u32(len(d))
        self.b += d

    def header(self, frame):
        self.i32(1_700_000_000)
        self.u32(5)
        self.string(frame)

    def done(self):
        return b"\x00\x01\x00\x00" + bytes(self.b)


# ros2_cdr: the first byte picks the schema (0 Image, 1 PointCloud2, 2 CameraInfo, 3 TFMessage).
img = Cdr()
img.header("camera")
w, h = 4, 3
img.u32(h)
img.u32(w)
img.string("16UC1")
img.u8(0)
img.u32(2 * w)
img.bytes(b"".join(struct.pack("<H", 800 + 10 * i) for i in range(w * h)))
out("ros2_cdr", "image_16uc1", b"\x00" + img.done())

pc = Cdr()
pc.header("lidar")
pc.u32(1)
pc.u32(4)
pc.u32(3)
for i, n in enumerate("xyz"):
    pc.string(n)
    pc.u32(4 * i)
    pc.u8(7)
    pc.u32(1)
pc.u8(0)
pc.u32(12)
pc.u32(48)
pc.bytes(b"".join(struct.pack("<fff", i, 2.0 * i, 0.5) for i in range(4)))
pc.u8(1)
out("ros2_cdr", "cloud_f32", b"\x01" + pc.done())

ci = Cdr()
ci.header("camera")
ci.u32(480)
ci.u32(640)
ci.string("plumb_bob")
ci.u32(5)
for _ in range(5):
    ci.f64(0.0)
for v in [525.0, 0, 319.5, 0, 525.0, 239.5, 0, 0, 1] + [1, 0, 0, 0, 1, 0, 0, 0, 1] + [525.0, 0, 319.5, 0, 0, 525.0, 239.5, 0, 0, 0, 1, 0]:
    ci.f64(float(v))
for v in [0, 0, 0, 0, 0, 0]:
    ci.u32(v)
ci.u8(0)
out("ros2_cdr", "camera_info", b"\x02" + ci.done())

tf = Cdr()
tf.u32(1)
tf.header("map")
tf.string("camera")
for v in [1.0, 2.0, 0.5, 0.0, 0.0, 0.0, 1.0]:
    tf.f64(v)
out("ros2_cdr", "tf", b"\x03" + tf.done())

# sweep_data: a 6 × 4 sweep in the layout of events::SweepData::to_bytes.
pan, tilt = 6, 4
ranges = [1500, 2200, 65535, 0, 3100, 900] * 4
sweep = b"TWSW" + struct.pack("<H", 1) + struct.pack("<q", 36_000_000)
sweep += struct.pack("<3d", 0.0, 0.0, 1.69) + struct.pack("<II", pan, tilt)
sweep += struct.pack("<3d", -51.566, 34.377, 8.0) + struct.pack("<I", len(ranges))
sweep += b"".join(struct.pack("<H", r) for r in ranges)
out("sweep_data", "small", sweep)

# fremen_series: the first byte picks the time source (0 inline, 1 a times text after a NUL,
# 2 regular).
out("fremen_series", "inline", b"\x00# t s\n0 1\n3600 0\n7200 1\n86400 1\n")
out("fremen_series", "times_file", b"\x011\n0\n1\n\x000\n3600\n90000\n")
out("fremen_series", "regular", b"\x021\n1\n0\n0\n1\n")
