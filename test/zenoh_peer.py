"""Zenoh peer process for the network isolation test (loopback-only configuration).

Usage: ``python zenoh_peer.py pub|sub LISTEN_PORT CONNECT_PORT SECONDS [scout]``. The peer listens
on ``tcp/127.0.0.1:LISTEN_PORT``, connects to ``tcp/127.0.0.1:CONNECT_PORT`` (0: none),
with multicast scouting and gossip off -- the project's loopback settings (config section
``zenoh_bridge.zenoh``: mode peer, listen on 127.0.0.1, no scouting). ``pub`` puts a
sample on ``truss/test/ping`` every 50 ms; ``sub`` prints ``GOT <n>`` after each sample.
``scout`` turns multicast scouting on (Zenoh's default; the test's positive control).
"""

from __future__ import annotations

import json
import sys
import time

import zenoh


def config(listen_port: int, connect_port: int, scout: bool = False) -> zenoh.Config:
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps("peer"))
    cfg.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{listen_port}"]))
    cfg.insert_json5("connect/endpoints",
                     json.dumps([f"tcp/127.0.0.1:{connect_port}"] if connect_port else []))
    cfg.insert_json5("scouting/multicast/enabled", "true" if scout else "false")
    cfg.insert_json5("scouting/gossip/enabled", "false")
    return cfg


def main() -> int:
    role, lport, cport, seconds = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), \
        float(sys.argv[4])
    got = 0
    scout = len(sys.argv) > 5 and sys.argv[5] == "scout"
    with zenoh.open(config(lport, cport, scout)) as session:
        if role == "sub":
            def on_sample(_sample):
                nonlocal got
                got += 1
                print(f"GOT {got}", flush=True)
            sub = session.declare_subscriber("truss/test/ping", on_sample)
            print("READY", flush=True)
            time.sleep(seconds)
            sub.undeclare()
        else:
            print("READY", flush=True)
            end = time.monotonic() + seconds
            k = 0
            while time.monotonic() < end:
                session.put("truss/test/ping", f"{k}")
                k += 1
                time.sleep(0.05)
    return 0


if __name__ == "__main__":
    sys.exit(main())
