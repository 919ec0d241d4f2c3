"""A ROS 2 robot as rmw_zenoh would put it on Zenoh, built only from
implementations nobody on p2x wrote: `eclipse-zenoh` (PyPI) for the
session, `rosbags` (PyPI) for the CDR messages and their RIHS01 type
hashes. It publishes the robot's pose (PoseStamped) and LaserScans to an
agent (plus one garbage sample and one scan out of bounds), and listens to the daemon's
OccupancyGrid and the agent's goal PoseStamped; it prints what it decoded
as JSON.

usage: ros2_peer.py DOMAIN AGENT_ENDPOINT DAEMON_ENDPOINT X Y YAW SECONDS
"""
import json
import math
import struct
import sys
import threading
import time

import numpy as np
import zenoh
from rosbags.typesys import Stores, get_typestore

STORE = get_typestore(Stores.ROS2_JAZZY)
GRID, SCAN, POSE = "nav_msgs/msg/OccupancyGrid", "sensor_msgs/msg/LaserScan", "geometry_msgs/msg/PoseStamped"


def dds(name):
    pkg, kind, short = name.split("/")
    return f"{pkg}::{kind}::dds_::{short}_"


def key(domain, topic, name):
    return f"{domain}/{topic}/{dds(name)}/{STORE.hash_rihs01(name)}"


def header(frame="map"):
    now = time.time()
    t = STORE.types["builtin_interfaces/msg/Time"](sec=int(now), nanosec=int((now % 1) * 1e9))
    return STORE.types["std_msgs/msg/Header"](stamp=t, frame_id=frame)


def pose_msg(x, y, yaw):
    T = STORE.types
    q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
    p = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0), orientation=q)
    return T[POSE](header=header(), pose=p)


def scan_msg():
    # 360 rays: a wall 3 m away over three quarters of the turn, no return (a frontier) over the rest
    n = 360
    inc = 2 * math.pi / n
    ranges = np.array([3.0 if k < 270 else math.inf for k in range(n)], dtype=np.float32)
    return STORE.types[SCAN](
        header=header("laser"), angle_min=-math.pi, angle_max=math.pi - inc, angle_increment=inc,
        time_increment=0.0, scan_time=0.1, range_min=0.05, range_max=12.0,
        ranges=ranges, intensities=np.zeros(0, dtype=np.float32))


def attachment(seq):
    # rmw_zenoh's: sequence number, source timestamp (ns), 16-byte GID
    return struct.pack("<qq", seq, time.time_ns()) + bytes(range(16))


def main():
    domain, agent_ep, daemon_ep = int(sys.argv[1]), sys.argv[2], sys.argv[3]
    x, y, yaw, seconds = float(sys.argv[4]), float(sys.argv[5]), float(sys.argv[6]), float(sys.argv[7])
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([agent_ep, daemon_ep]))
    session = zenoh.open(conf)
    got = {"map": None, "goal": None, "maps": 0, "goals": 0}
    lock = threading.Lock()

    def on_map(sample):
        with lock:
            got["maps"] += 1
            got["map"] = (str(sample.key_expr), sample.payload.to_bytes(),
                          sample.attachment.to_bytes() if sample.attachment is not None else b"")

    def on_goal(sample):
        with lock:
            got["goals"] += 1
            got["goal"] = (str(sample.key_expr), sample.payload.to_bytes())

    subs = [session.declare_subscriber(f"{domain}/map/{dds(GRID)}/*", on_map),
            session.declare_subscriber(f"{domain}/goal_pose/{dds(POSE)}/*", on_goal)]
    pose_pub = session.declare_publisher(key(domain, "pose", POSE))
    scan_pub = session.declare_publisher(key(domain, "scan", SCAN))
    end = time.time() + seconds
    seq = 0
    scan_bytes = bytes(STORE.serialize_cdr(scan_msg(), SCAN))
    while time.time() < end:
        seq += 1
        pose_pub.put(bytes(STORE.serialize_cdr(pose_msg(x, y, yaw), POSE)), attachment=attachment(seq))
        scan_pub.put(scan_bytes, attachment=attachment(seq))
        if seq == 3:
            scan_pub.put(b"\x00\x01\x00\x00garbage that is no LaserScan", attachment=attachment(seq))
            # a well-formed LaserScan that breaks the fleet's bounds (a negative range_max)
            bad = scan_msg()
            bad.range_max = -1.0
            scan_pub.put(bytes(STORE.serialize_cdr(bad, SCAN)), attachment=attachment(seq))
        with lock:
            last_map = got["map"]
            done = got["goal"] is not None and last_map is not None
        # the first map may come before the first scan's tiles: wait for one that shows the scan
        done = done and bool((STORE.deserialize_cdr(last_map[1], GRID).data == 0).any())
        if done:
            break
        time.sleep(0.1)
    out = {"hashes": {n: STORE.hash_rihs01(n) for n in (GRID, SCAN, POSE)}, "scans_sent": seq,
           "maps": got["maps"], "goals": got["goals"]}
    if got["map"] is not None:
        k, payload, att = got["map"]
        m = STORE.deserialize_cdr(payload, GRID)
        values = {}
        for v in m.data.tolist():
            values[str(v)] = values.get(str(v), 0) + 1
        res = float(m.info.resolution)
        ox, oy = m.info.origin.position.x, m.info.origin.position.y
        col, row = int((x - ox) / res), int((y - oy) / res)
        at = int(m.data[row * m.info.width + col]) if 0 <= col < m.info.width and 0 <= row < m.info.height else None
        seq_no, stamp = struct.unpack("<qq", att[:16]) if len(att) >= 32 else (None, None)
        out["map"] = {"key": k, "frame_id": m.header.frame_id, "width": m.info.width, "height": m.info.height,
                      "resolution": res, "origin": [ox, oy, m.info.origin.position.z],
                      "orientation_w": m.info.origin.orientation.w, "values": values, "at_robot": at,
                      "attachment_len": len(att), "attachment_seq": seq_no}
    if got["goal"] is not None:
        k, payload = got["goal"]
        g = STORE.deserialize_cdr(payload, POSE)
        out["goal"] = {"key": k, "frame_id": g.header.frame_id, "x": g.pose.position.x, "y": g.pose.position.y}
    for s in subs:
        s.undeclare()
    session.close()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
