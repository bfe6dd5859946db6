"""Writes a ROS 2 MCAP with sensor_msgs/msg/PointCloud2 in several vendor layouts, using the
independent `mcap-ros2-support` writer, and a JSON file with the expected points.

Usage: write_ros2_pointcloud2.py OUT.mcap TRUTH.json

Layouts: Ouster (t uint32 ns relative, organised, padded), Velodyne (time float32 s relative,
negative offsets), Hesai (timestamp float64 s absolute), Livox-like (timestamp float64 ns
absolute, big-endian data). Each cloud has one NaN point, which the reader must skip.
"""

import json
import random
import struct
import sys

from mcap_ros2.writer import Writer

POINTCLOUD2 = """std_msgs/Header header
uint32 height
uint32 width
PointField[] fields
bool    is_bigendian
uint32  point_step
uint32  row_step
uint8[] data
bool is_dense
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: sensor_msgs/PointField
uint8 INT8    = 1
uint8 UINT8   = 2
uint8 INT16   = 3
uint8 UINT16  = 4
uint8 INT32   = 5
uint8 UINT32  = 6
uint8 FLOAT32 = 7
uint8 FLOAT64 = 8
string name
uint32 offset
uint8  datatype
uint32 count
"""

FMT = {1: "b", 2: "B", 3: "h", 4: "H", 5: "i", 6: "I", 7: "f", 8: "d"}
SIZE = {1: 1, 2: 1, 3: 2, 4: 2, 5: 4, 6: 4, 7: 4, 8: 8}

# name, offset, datatype for each layout; point_step; time kind.
LAYOUTS = {
    "/ouster/points": dict(
        fields=[("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("intensity", 16, 7), ("t", 20, 6),
                ("reflectivity", 24, 4), ("ring", 26, 4), ("ambient", 28, 4), ("range", 32, 6)],
        point_step=48, time="rel_ns", height=2, big=False),
    "/velodyne_points": dict(
        fields=[("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("intensity", 12, 7), ("ring", 16, 4),
                ("time", 18, 7)],
        point_step=22, time="rel_s", height=1, big=False),
    "/hesai/pandar": dict(
        fields=[("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("intensity", 12, 7),
                ("timestamp", 16, 8), ("ring", 24, 4)],
        point_step=32, time="abs_s", height=1, big=False),
    "/livox/lidar": dict(
        fields=[("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("intensity", 12, 7),
                ("line", 16, 2), ("timestamp", 17, 8)],
        point_step=25, time="abs_ns", height=1, big=True),
}


def exact(rng, lo, hi):
    """A random float exactly representable as float32 (a multiple of 1/64)."""
    return round(rng.uniform(lo, hi) * 64) / 64


def cloud(topic, layout, stamp_ns, rng):
    n = 40
    big = layout["big"]
    order = ">" if big else "<"
    step = layout["point_step"]
    stamp = stamp_ns // 1_000_000_000 + (stamp_ns % 1_000_000_000) * 1e-9
    points, data, truth = [], bytearray(), []
    for i in range(n):
        x, y, z = exact(rng, -30, 30), exact(rng, -30, 30), exact(rng, -3, 3)
        if i == 7:
            x = float("nan")
        ns = rng.randrange(0, 100_000_000)  # within 0.1 s
        values = {"x": x, "y": y, "z": z, "intensity": float(rng.randrange(0, 255)),
                  "ring": rng.randrange(0, 64), "line": rng.randrange(0, 6),
                  "reflectivity": 7, "ambient": 9, "range": 1234}
        if layout["time"] == "rel_ns":
            values["t"] = ns
            t_abs = stamp + ns * 1e-9
        elif layout["time"] == "rel_s":
            rel = struct.unpack("f", struct.pack("f", ns * 1e-9 - 0.05))[0]
            values["time"] = rel
            t_abs = stamp + rel
        elif layout["time"] == "abs_s":
            t_abs = stamp + ns * 1e-9
            values["timestamp"] = t_abs
        else:
            values["timestamp"] = float(stamp_ns + ns)
            t_abs = (stamp_ns + ns) * 1e-9
        point = bytearray(step)
        for name, offset, datatype in layout["fields"]:
            struct.pack_into(order + FMT[datatype], point, offset, values[name])
        data += point
        if i != 7:
            ring = values["line"] if topic == "/livox/lidar" else values["ring"]
            truth.append([x, y, z, t_abs, values["intensity"], ring])
    height = layout["height"]
    width = n // height
    msg = {
        "header": {"stamp": {"sec": stamp_ns // 1_000_000_000,
                             "nanosec": stamp_ns % 1_000_000_000},
                   "frame_id": "lidar"},
        "height": height, "width": width,
        "fields": [{"name": nm, "offset": off, "datatype": dt, "count": 1}
                   for nm, off, dt in layout["fields"]],
        "is_bigendian": big, "point_step": step, "row_step": step * width,
        "data": bytes(data), "is_dense": False,
    }
    first = min(p[3] for p in truth)
    return msg, {"topic": topic, "first_point_time": first, "points": truth}


def main():
    out, truth_path = sys.argv[1], sys.argv[2]
    rng = random.Random(42)
    clouds = []
    with open(out, "wb") as f:
        writer = Writer(f)
        schema = writer.register_msgdef("sensor_msgs/msg/PointCloud2", POINTCLOUD2)
        for k in range(3):
            for topic, layout in LAYOUTS.items():
                stamp_ns = 1_700_000_000_123_456_789 + k * 100_000_000
                msg, truth = cloud(topic, layout, stamp_ns, rng)
                writer.write_message(topic, schema, msg, log_time=stamp_ns)
                clouds.append(truth)
        writer.finish()
    with open(truth_path, "w") as f:
        json.dump({"clouds": clouds}, f)


if __name__ == "__main__":
    main()
