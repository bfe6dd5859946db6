"""An independent ROS 2-on-Zenoh client for egomap's ROS 2 node: `eclipse-zenoh` for the
transport, `rosbags` (its Jazzy type store) for the CDR messages and the RIHS01 type hashes.

Usage: ros2_client.py --connect tcp/127.0.0.1:PORT --scans N --out RESULT.json

It waits until egomap's rmw_zenoh liveliness tokens show the node `/egomap` and its `/odom`
publisher, subscribes `/odom` and `/tf`, publishes N PointCloud2 scans of a simulated room at
10 Hz on `/ouster/points` (rmw_zenoh key, attachment with sequence number, time and GID), waits
for the Odometry of each, checks every key's type hash against rosbags' own RIHS01 and every
attachment's form, and writes what it received as JSON.
"""

import argparse
import json
import struct
import sys
import threading
import time

import numpy as np
import zenoh
from rosbags.typesys import Stores, get_typestore

TS = get_typestore(Stores.ROS2_JAZZY)
POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
ODOMETRY = "nav_msgs/msg/Odometry"
TFMESSAGE = "tf2_msgs/msg/TFMessage"


def dds(name):
    pkg, kind, ty = name.split("/")
    return f"{pkg}::{kind}::dds_::{ty}_"


def key(topic, name):
    return f"0/{topic.strip('/')}/{dds(name)}/{TS.hash_rihs01(name)}"


def room_scan(x):
    """Rays from (x, 0, 1.5) to the walls of the room [-5, 5] x [-4, 4] x [0, 3] with a pillar, in
    the sensor's frame (as a lidar driver publishes them)."""
    az = np.radians(np.arange(0, 360, 1.0))
    el = np.radians(np.linspace(-40, 40, 24))
    a, e = np.meshgrid(az, el)
    d = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1).reshape(-1, 3)
    o = np.array([x, 0.0, 1.5])
    lo, hi = np.array([-5.0, -4.0, 0.0]), np.array([5.0, 4.0, 3.0])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(d > 0, (hi - o) / d, np.where(d < 0, (lo - o) / d, np.inf))
    r = t.min(axis=1)
    # A 1 m pillar at (2, 2): the nearer hit wins (a slab test per ray).
    plo, phi = np.array([1.5, 1.5, 0.0]), np.array([2.5, 2.5, 3.0])
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (plo - o) / d, (phi - o) / d
    tn = np.nanmax(np.minimum(t1, t2), axis=1)
    tf = np.nanmin(np.maximum(t1, t2), axis=1)
    hit = (tn <= tf) & (tn > 0)
    r = np.where(hit & (tn < r), tn, r)
    return (d * r[:, None]).astype(np.float32)


def cloud(points, stamp):
    Time = TS.types["builtin_interfaces/msg/Time"]
    Header = TS.types["std_msgs/msg/Header"]
    Field = TS.types["sensor_msgs/msg/PointField"]
    Cloud = TS.types[POINTCLOUD2]
    n = len(points)
    data = np.zeros(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("t", "<u4")])
    data["x"], data["y"], data["z"] = points[:, 0], points[:, 1], points[:, 2]
    sec = int(stamp)
    msg = Cloud(
        header=Header(stamp=Time(sec=sec, nanosec=int(round((stamp - sec) * 1e9))), frame_id="sensor"),
        height=1,
        width=n,
        fields=[Field(name=c, offset=4 * i, datatype=7 if c != "t" else 6, count=1)
                for i, c in enumerate("xyzt")],
        is_bigendian=False,
        point_step=16,
        row_step=16 * n,
        data=np.frombuffer(data.tobytes(), dtype=np.uint8),
        is_dense=True,
    )
    return bytes(TS.serialize_cdr(msg, POINTCLOUD2))


def attachment(seq, gid):
    return struct.pack("<qqB", seq, time.time_ns(), 16) + gid


def check_attachment(att):
    raw = att.to_bytes() if att is not None else b""
    if len(raw) != 33 or raw[16] != 16:
        raise ValueError(f"attachment of {len(raw)} bytes is not rmw_zenoh's")
    seq, stamp = struct.unpack_from("<qq", raw)
    return seq, stamp


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    ap.add_argument("--scans", type=int, default=10)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    result = {"odometry": [], "tf": [], "errors": [], "tokens": []}
    lock = threading.Lock()

    def on(kind, name):
        expected = key("/odom" if kind == "odometry" else "/tf", name)

        def callback(sample):
            with lock:
                try:
                    if str(sample.key_expr) != expected:
                        raise ValueError(f"{sample.key_expr} is not {expected}")
                    seq, _ = check_attachment(sample.attachment)
                    msg = TS.deserialize_cdr(sample.payload.to_bytes(), name)
                    if kind == "odometry":
                        p, q = msg.pose.pose.position, msg.pose.pose.orientation
                        result["odometry"].append({
                            "seq": seq,
                            "stamp": msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9,
                            "frame_id": msg.header.frame_id,
                            "child_frame_id": msg.child_frame_id,
                            "pose": [p.x, p.y, p.z, q.x, q.y, q.z, q.w],
                            "twist_x": msg.twist.twist.linear.x,
                        })
                    else:
                        result["tf"].append([
                            [t.header.frame_id, t.child_frame_id] for t in msg.transforms])
                except Exception as e:  # recorded; the Rust test fails on any
                    result["errors"].append(f"{kind}: {e!r}")
        return callback

    subs = [
        session.declare_subscriber(f"0/odom/{dds(ODOMETRY)}/*", on("odometry", ODOMETRY)),
        session.declare_subscriber(f"0/tf/{dds(TFMESSAGE)}/*", on("tf", TFMESSAGE)),
    ]
    # egomap's graph entries as `ros2 node list` / `ros2 topic list` would find them.
    deadline = time.time() + 20
    while time.time() < deadline:
        tokens = [str(r.ok.key_expr) for r in session.liveliness().get("@ros2_lv/0/**", timeout=2.0)
                  if r.ok is not None]
        node = [t for t in tokens if "/NN/%/%/egomap" in t]
        odom = [t for t in tokens if "/MP/%/%/egomap/%odom/" in t]
        if node and odom:
            result["tokens"] = sorted(tokens)
            break
        time.sleep(0.1)
    else:
        result["errors"].append("no liveliness token of /egomap and its /odom publisher")
    odom_hash = TS.hash_rihs01(ODOMETRY)
    if result["tokens"] and not any(t.endswith(f"{dds(ODOMETRY)}/{odom_hash}/::,10:,:,:,,")
                                    for t in result["tokens"]):
        result["errors"].append("the /odom token does not carry the Jazzy hash and QoS")
    publisher = session.declare_publisher(key("/ouster/points", POINTCLOUD2))
    gid = bytes(range(16))
    time.sleep(0.5)  # routes through the router
    for i in range(args.scans):
        publisher.put(cloud(room_scan(0.05 * i), 100.0 + 0.1 * i), attachment=attachment(i + 1, gid))
        time.sleep(0.1)
    # Until one Odometry per scan, or 3 s without a new one (the server may drop or refuse scans).
    deadline, seen, last_new = time.time() + 20, 0, time.time()
    while time.time() < deadline and time.time() - last_new < 3:
        with lock:
            if len(result["odometry"]) >= args.scans and len(result["tf"]) >= args.scans:
                break
            if len(result["odometry"]) > seen:
                seen, last_new = len(result["odometry"]), time.time()
        time.sleep(0.05)
    with lock:
        result["hashes"] = {n: TS.hash_rihs01(n) for n in
                            [POINTCLOUD2, ODOMETRY, TFMESSAGE, "sensor_msgs/msg/Imu",
                             "sensor_msgs/msg/LaserScan", "sensor_msgs/msg/MultiEchoLaserScan",
                             "sensor_msgs/msg/JointState"]}
        with open(args.out, "w") as f:
            json.dump(result, f, indent=1)
    for s in subs:
        s.undeclare()
    session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
