"""A stand-alone Zenoh client process for test_zenoh_bridge (no ROS imported).

Connects as a peer to ``--connect`` (loopback, no scouting), subscribes to ``--sub`` until
``--count`` samples arrived, or with ``--until FIELD=VALUE`` until a sample's JSON field has
that value (or ``--timeout``), then runs each ``--get KEY`` and each
``--plan KEY JSON`` query; prints one JSON line per event:
``{"event": "sample"|"reply"|"error"|"done", "key": ..., "value": ...}``.
"""

import argparse
import json
import sys
import time

import zenoh


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", required=True)
    ap.add_argument("--sub", default=None)
    ap.add_argument("--count", type=int, default=0)
    ap.add_argument("--until", default=None, metavar="FIELD=VALUE")
    ap.add_argument("--get", action="append", default=[])
    ap.add_argument("--plan", nargs=2, action="append", default=[], metavar=("KEY", "JSON"))
    ap.add_argument("--timeout", type=float, default=20.0)
    args = ap.parse_args()
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false")

    def emit(event, key, value):
        print(json.dumps({"event": event, "key": key, "value": value}), flush=True)

    with zenoh.open(conf) as session:
        deadline = time.monotonic() + args.timeout
        if args.sub:
            seen = []
            sub = session.declare_subscriber(args.sub)
            print(json.dumps({"event": "subscribed"}), flush=True)
            field, _, want = (args.until or "").partition("=")
            while time.monotonic() < deadline and (len(seen) < args.count or args.until):
                sample = sub.try_recv()
                if sample is None:
                    time.sleep(0.005)
                    continue
                seen.append(1)
                value = json.loads(sample.payload.to_string())
                emit("sample", str(sample.key_expr), value)
                if args.until and str(value.get(field)) == want:
                    break
            sub.undeclare()
        for key in args.get:
            for reply in session.get(key, timeout=5.0):
                if reply.ok is not None:
                    emit("reply", str(reply.ok.key_expr), json.loads(reply.ok.payload.to_string()))
                else:
                    emit("error", key, reply.err.payload.to_string())
        for key, payload in args.plan:
            got = False
            for reply in session.get(key, payload=payload, timeout=10.0):
                got = True
                if reply.ok is not None:
                    emit("reply", str(reply.ok.key_expr), json.loads(reply.ok.payload.to_string()))
                else:
                    emit("error", key, json.loads(reply.err.payload.to_string()))
            if not got:
                emit("noreply", key, None)
    emit("done", None, None)
    return 0


if __name__ == "__main__":
    sys.exit(main())
