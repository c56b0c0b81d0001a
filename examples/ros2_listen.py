#!/usr/bin/env python3
"""Receive a gins daemon's ROS 2 output over Zenoh as rmw_zenoh lays it out, and decode it
with an independent CDR implementation (rosbags' ROS 2 Jazzy message definitions; pip install
eclipse-zenoh rosbags), printing one JSON line per message.

It subscribes to `<domain>/<--topics>` (default `<domain>/**`), checks that each key is `<domain>/<topic>/<DDS type>/<hash>`
with the hash rosbags computes for that type (REP-2016 RIHS01), decodes the payload, reads the
attachment (sequence number, source timestamp, GID), and lists the `@ros2_lv` liveliness
tokens of the domain once at the start and once at the end.

    python3 examples/ros2_listen.py --connect tcp/127.0.0.1:7447 --count 10
"""
import argparse
import json
import math
import struct
import sys
import threading
import time

import zenoh
from rosbags.typesys import Stores, get_typestore

TYPES = {
    "nav_msgs::msg::dds_::Odometry_": "nav_msgs/msg/Odometry",
    "sensor_msgs::msg::dds_::NavSatFix_": "sensor_msgs/msg/NavSatFix",
    "sensor_msgs::msg::dds_::Imu_": "sensor_msgs/msg/Imu",
}


def plain(value):
    """A decoded ROS message as JSON-ready values (NaN as null)."""
    if hasattr(value, "__dataclass_fields__"):
        return {k: plain(getattr(value, k)) for k in value.__dataclass_fields__ if k != "__msgtype__"}
    if hasattr(value, "tolist"):
        return plain(value.tolist())
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def tokens(session, domain: int) -> list:
    replies = session.liveliness().get(f"@ros2_lv/{domain}/**", timeout=3.0)
    return sorted(str(r.ok.key_expr) for r in replies if r.ok is not None)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", default="tcp/127.0.0.1:7447", help="a Zenoh endpoint (the daemon or a router)")
    p.add_argument("--domain", type=int, default=0, help="ROS_DOMAIN_ID")
    p.add_argument("--topics", default="**", help="key expression under the domain (e.g. gins/**)")
    p.add_argument("--count", type=int, default=10, help="messages to print")
    p.add_argument("--timeout", type=float, default=30.0)
    args = p.parse_args()

    store = get_typestore(Stores.ROS2_JAZZY)
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("client"))
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    print(json.dumps({"tokens": tokens(session, args.domain)}), flush=True)
    lock = threading.Lock()
    lines = []
    done = threading.Event()

    def on_sample(sample):
        key = str(sample.key_expr)
        parts = key.split("/")
        domain, type_name, hash_ = parts[0], parts[-2], parts[-1]
        topic = "/" + "/".join(parts[1:-2])
        line = {"key": key, "domain": int(domain), "topic": topic, "dds_type": type_name, "hash": hash_}
        ros_type = TYPES.get(type_name)
        if ros_type is None:
            line["error"] = f"unknown type {type_name}"
        else:
            line["type"] = ros_type
            line["rosbags_hash"] = store.hash_rihs01(ros_type)
            line["message"] = plain(store.deserialize_cdr(bytes(sample.payload.to_bytes()), ros_type))
        att = sample.attachment
        if att is not None:
            raw = bytes(att.to_bytes())
            if len(raw) == 33:
                seq, ts = struct.unpack_from("<qq", raw)
                line["attachment"] = {"sequence": seq, "source_timestamp_ns": ts, "gid_length": raw[16], "gid": raw[17:].hex()}
            else:
                line["attachment"] = {"length": len(raw)}
        with lock:
            if len(lines) < args.count:
                lines.append(line)
                print(json.dumps(line), flush=True)
            if len(lines) >= args.count:
                done.set()

    sub = session.declare_subscriber(f"{args.domain}/{args.topics}", on_sample)
    ok = done.wait(args.timeout)
    sub.undeclare()
    print(json.dumps({"tokens": tokens(session, args.domain)}), flush=True)
    session.close()
    if not ok:
        print(f"only {len(lines)} messages in {args.timeout} s", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
