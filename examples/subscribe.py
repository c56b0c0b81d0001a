#!/usr/bin/env python3
"""Subscribe to a gins daemon's fused state from Python (zenoh-python: pip install eclipse-zenoh).

Prints one line per state: time of validity, mode, position, horizontal 1-sigma, and the
latency from the daemon's publication to this process. With --json, prints each decoded
message as one JSON object. The schema is documented in docs/daemon.md.

    python3 examples/subscribe.py                      # the default daemon on this machine
    python3 examples/subscribe.py --connect tcp/192.168.1.10:7447 --count 10
"""
import argparse
import json
import math
import sys
import time

import zenoh

SCHEMA = "gins.state/1"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", default="tcp/127.0.0.1:7447", help="daemon or router endpoint")
    p.add_argument("--key", default="gins/*/state", help="key expression")
    p.add_argument("--count", type=int, default=0, help="exit after N states (0: run until ^C)")
    p.add_argument("--timeout", type=float, default=0, help="fail if no state within T s (0: wait)")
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
                    print(f"no state within {args.timeout} s", file=sys.stderr)
                    return 1
                time.sleep(0.002)
                continue
            last = time.monotonic()
            state = json.loads(sample.payload.to_bytes())
            if state.get("schema") != SCHEMA:
                print(f"unexpected schema {state.get('schema')!r}", file=sys.stderr)
                return 2
            latency_ms = (time.time() - state["publish_unix_s"]) * 1e3
            if args.json:
                state["key"] = str(sample.key_expr)
                state["encoding"] = str(sample.encoding)
                print(json.dumps(state), flush=True)
            else:
                sigma_h = math.hypot(state["sigma_pos_n_m"][0], state["sigma_pos_n_m"][1])
                print(
                    f"{sample.key_expr}  t {state['t_s']:.3f} s  {state['mode']:<10}  "
                    f"{state['lat_deg']:.7f} {state['lon_deg']:.7f} {state['h_m']:.2f} m  "
                    f"sigma_h {sigma_h:.2f} m  latency {latency_ms:.1f} ms",
                    flush=True,
                )
            seen += 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
