#!/usr/bin/env python3
"""Receive what a gins daemon's MAVLink output sends, as an autopilot would (pymavlink: pip
install pymavlink), and print each message as one JSON line.

Point an output at this script (`target = "udp:127.0.0.1:14551"` in an `[[output]]` with
`kind = "mavlink"`) and it prints every GPS_INPUT, ODOMETRY and SET_GPS_GLOBAL_ORIGIN it
decodes, with its sender's sysid/compid and the wall time of reception. It ends after
--count messages, or after --idle seconds without one once the first has come.

    python3 examples/mavlink_listen.py --listen 127.0.0.1:14551 --count 20
"""
import argparse
import json
import math
import sys
import time

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

WANTED = ("GPS_INPUT", "ODOMETRY", "SET_GPS_GLOBAL_ORIGIN")


def finite_or_none(value):
    """JSON has no NaN: an unknown covariance entry becomes null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, list):
        return [finite_or_none(v) for v in value]
    return value


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--listen", default="127.0.0.1:14551", help="address to receive on")
    p.add_argument("--count", type=int, default=0, help="stop after this many messages (0: no limit)")
    p.add_argument("--idle", type=float, default=5.0, help="stop after this long without a message (s)")
    p.add_argument("--timeout", type=float, default=60.0, help="give up if nothing comes in this long (s)")
    args = p.parse_args()

    link = mavutil.mavlink_connection(f"udpin:{args.listen}", dialect="common")
    link.mav = mavlink2.MAVLink(link)
    link.mav.robust_parsing = True
    print(json.dumps({"listening": args.listen}), flush=True)
    started = time.monotonic()
    last = None
    n = 0
    while True:
        msg = link.recv_match(type=list(WANTED), blocking=True, timeout=0.2)
        now = time.monotonic()
        if msg is None:
            if last is None and now - started > args.timeout:
                print("no message received", file=sys.stderr)
                return 1
            if last is not None and now - last > args.idle:
                return 0
            continue
        last = now
        fields = {k: finite_or_none(v) for k, v in msg.to_dict().items()}
        fields["sysid"] = msg.get_srcSystem()
        fields["compid"] = msg.get_srcComponent()
        fields["received_unix_s"] = time.time()
        print(json.dumps(fields), flush=True)
        n += 1
        if args.count and n >= args.count:
            return 0


if __name__ == "__main__":
    sys.exit(main())
