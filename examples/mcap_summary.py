#!/usr/bin/env python3
"""Read an MCAP recording of gins with the reference Python reader (pip install mcap lz4) and
print what it holds as JSON: one line with its channels (topic, schema, encoding, message
count) and chunk compressions, then, with --dump TOPIC, one line per message of that topic
(its log time in ns and its decoded JSON).

    python3 examples/mcap_summary.py drive.mcap
    python3 examples/mcap_summary.py drive.mcap --dump /gins/solution
"""
import argparse
import json
import sys

from mcap.reader import make_reader


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("file")
    p.add_argument("--dump", action="append", default=[], help="print every message of this topic")
    args = p.parse_args()
    with open(args.file, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        counts = summary.statistics.channel_message_counts
        channels = []
        for c in sorted(summary.channels.values(), key=lambda c: c.id):
            schema = summary.schemas.get(c.schema_id)
            channels.append({"topic": c.topic, "schema": schema.name if schema else None, "encoding": c.message_encoding, "messages": counts.get(c.id, 0)})
        compressions = sorted({ci.compression for ci in summary.chunk_indexes})
        print(json.dumps({"channels": channels, "chunks": len(summary.chunk_indexes), "compression": compressions, "library": reader.get_header().library}))
        if args.dump:
            for schema, channel, message in reader.iter_messages(topics=args.dump, log_time_order=True):
                print(json.dumps({"topic": channel.topic, "log_time_ns": message.log_time, "message": json.loads(message.data)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
