#!/usr/bin/env python3
"""Subscribe to a gins daemon's fused state from Python (zenoh-python: pip install eclipse-zenoh).

Prints one line per state: time of validity, mode, position, horizontal 1-sigma, and the
latency from the daemon's publication to this process; with --key gins/*/status, one line per
status (mode, whether there is a solution, the GNSS clock check). With --json, prints each
decoded message as one JSON object. The schema is documented in docs/daemon.md: optional
fields (gnss_age_s, a status's t_s and sigma_horizontal_m ...) may be absent, and no field is
ever null or NaN. A state with has_solution false (waiting, aligning) carries only its mode.

    python3 examples/subscribe.py                      # the default daemon on this machine
    python3 examples/subscribe.py --connect tcp/192.168.1.10:7447 --count 10
    python3 examples/subscribe.py --key 'gins/*/status'
"""
import argparse
import json
import math
import sys
import time

import zenoh

SCHEMAS = ("gins.state/3", "gins.status/2")


def num(message: dict, key: str, spec: str) -> str:
    """A number formatted, or '-' where the schema lets the field be absent."""
    value = message.get(key)
    return "-" if value is None else format(value, spec)


def describe(key: str, m: dict) -> str:
    if m["schema"] == "gins.status/2":
        clock = m.get("clock", {})
        mismatch = "  CLOCK MISMATCH (gnss - imu = {} s)".format(num(clock, "gnss_minus_imu_s", ".3f")) if clock.get("mismatch") else ""
        return (
            f"{key}  t {num(m, 't_s', '.3f')} s  {m['mode']:<10}  solution {m.get('has_solution')}  "
            f"sigma_h {num(m, 'sigma_horizontal_m', '.2f')} m  gnss age {num(m, 'gnss_age_s', '.1f')} s{mismatch}"
        )
    if not m["has_solution"]:
        return f"{key}  t {num(m, 't_s', '.3f')} s  {m['mode']:<10}  no solution yet"
    sigma_h = math.hypot(m["sigma_pos_n_m"][0], m["sigma_pos_n_m"][1])
    latency_ms = (time.time() - m["publish_unix_s"]) * 1e3
    return (
        f"{key}  t {m['t_s']:.3f} s  {m['mode']:<10}  "
        f"{m['lat_deg']:.7f} {m['lon_deg']:.7f} {m['h_m']:.2f} m ({m.get('height_datum', 'ellipsoid')})  "
        f"sigma_h {sigma_h:.2f} m  gnss age {num(m, 'gnss_age_s', '.1f')} s  latency {latency_ms:.1f} ms"
    )


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", default="tcp/127.0.0.1:7447", help="daemon or router endpoint")
    p.add_argument("--key", default="gins/*/state", help="key expression")
    p.add_argument("--count", type=int, default=0, help="exit after N messages (0: run until ^C)")
    p.add_argument("--timeout", type=float, default=0, help="fail if no message within T s (0: wait)")
    p.add_argument("--json", action="store_true", help="print decoded messages as JSON")
    args = p.parse_args()

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("scouting/multicast/enabled", "false")

    seen = 0
    with zenoh.open(conf) as session:
        sub = session.declare_subscriber(args.key)
        last = time.monotonic()
        while args.count == 0 or seen < args.count:
            sample = sub.try_recv()
            if sample is None:
                if args.timeout and time.monotonic() - last > args.timeout:
                    print(f"no message within {args.timeout} s", file=sys.stderr)
                    return 1
                time.sleep(0.002)
                continue
            last = time.monotonic()
            message = json.loads(sample.payload.to_bytes())
            if message.get("schema") not in SCHEMAS:
                print(f"unexpected schema {message.get('schema')!r}", file=sys.stderr)
                return 2
            if args.json:
                message["key"] = str(sample.key_expr)
                message["encoding"] = str(sample.encoding)
                print(json.dumps(message), flush=True)
            else:
                print(describe(str(sample.key_expr), message), flush=True)
            seen += 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
