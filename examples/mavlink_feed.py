#!/usr/bin/env python3
"""Send a flight controller's MAVLink stream to a gins daemon, as PX4 sends it (pymavlink:
pip install pymavlink).

A vehicle at rest at --lat/--lon/--h: HIGHRES_IMU at --imu-hz (the reaction to gravity and
the Earth's rotation, FRD body axes level and facing north) and GPS_RAW_INT at 5 Hz with its
MAVLink 2 accuracy and ellipsoidal-height fields, both stamped on the autopilot's boot clock.
Use it to check a daemon's `mavlink` source end to end before connecting an autopilot:

    python3 examples/mavlink_feed.py --target 127.0.0.1:14550 --seconds 60
"""
import argparse
import math
import sys
import time

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

G = 9.80665
OMEGA_EARTH = 7.2921151467e-5
HIGHRES_ACCEL_GYRO = 0b11_1111  # fields_updated: x/y/z accel and gyro are fresh


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--target", default="127.0.0.1:14550", help="the daemon's mavlink bind address")
    p.add_argument("--seconds", type=float, default=60.0, help="sensor time to send (s)")
    p.add_argument("--speed", type=float, default=1.0, help="times real time (0: as fast as loopback takes it)")
    p.add_argument("--imu-hz", type=float, default=100.0)
    p.add_argument("--lat", type=float, default=47.4)
    p.add_argument("--lon", type=float, default=8.5)
    p.add_argument("--h", type=float, default=430.0, help="ellipsoidal height (m)")
    p.add_argument("--geoid", type=float, default=47.0, help="geoid height N (m): alt = h - N")
    args = p.parse_args()

    link = mavutil.mavlink_connection(f"udpout:{args.target}", source_system=1, source_component=1, dialect="common")
    link.mav = mavlink2.MAVLink(link, srcSystem=1, srcComponent=1)
    lat = math.radians(args.lat)
    # At rest, level, facing north: the accelerometers read -g on the down axis, the gyros the
    # Earth rate (north and down components).
    gyro = (OMEGA_EARTH * math.cos(lat), 0.0, -OMEGA_EARTH * math.sin(lat))
    boot_s = 5.0
    n = int(args.seconds * args.imu_hz)
    start = time.monotonic()
    for k in range(n):
        t = boot_s + k / args.imu_hz
        usec = int(round(t * 1e6))
        link.mav.highres_imu_send(usec, 0.0, 0.0, -G, *gyro, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 25.0, HIGHRES_ACCEL_GYRO, 0)
        if k % int(args.imu_hz / 5) == 0:
            link.mav.gps_raw_int_send(
                usec, 3, int(round(args.lat * 1e7)), int(round(args.lon * 1e7)), int(round((args.h - args.geoid) * 1e3)),
                90, 140, 0, 0, 14,
                alt_ellipsoid=int(round(args.h * 1e3)), h_acc=1000, v_acc=1500, vel_acc=100,
            )
        if args.speed > 0:
            due = start + (k + 1) / args.imu_hz / args.speed
            time.sleep(max(0.0, due - time.monotonic()))
        elif k % 40 == 0:
            time.sleep(0.002)  # loopback UDP drops when the receiver's buffer overflows
    print(f"sent {n} HIGHRES_IMU and {len(range(0, n, int(args.imu_hz / 5)))} GPS_RAW_INT", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
