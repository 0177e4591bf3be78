"""Decode a run's bag with third-party readers only, as someone without this project would.

    python test/bag_readers_standalone.py BAG_DIR

Before anything else, imports of ``truss_assembly``, ``truss_assembly_interfaces``,
``rclpy`` and ``rosidl*`` are made to fail (a ``sys.meta_path`` blocker), so every type
must come from the definitions stored in the bag. Then:

* rosbags ``AnyReader`` with an EMPTY default typestore (even the standard ROS types come
  from the bag's stored definitions) deserializes every message;
* the ``mcap`` reader with ``mcap_ros2``'s ``DecoderFactory`` (schemas of the MCAP file)
  decodes every message.

Prints one JSON object: per reader, messages per topic, plus a few decoded fields
(the sequence's strut order and the last installed-strut list, from both readers).
"""

from __future__ import annotations

import importlib.abc
import json
import sys

BLOCKED = ("truss_assembly", "truss_assembly_interfaces", "rclpy", "rosidl")


class _Blocker(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if any(name == b or name.startswith(b + ".") or name.startswith(b + "_")
               for b in BLOCKED):
            raise ImportError(f"blocked: {name} (the bag must describe itself)")
        return None


sys.meta_path.insert(0, _Blocker())


def main(bag: str) -> int:
    from pathlib import Path

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out: dict = {"rosbags": {}, "mcap": {}}
    empty = get_typestore(Stores.EMPTY)
    own = ("truss_assembly", "nav_msgs", "visualization")
    assert not [t for t in empty.types if t.startswith(own)]
    with AnyReader([Path(bag)], default_typestore=empty) as rd:
        # every recorded topic, also one without messages (e.g. no robot left its plan)
        out["rosbags"] = {conn.topic: 0 for conn in rd.connections}
        for conn, _t, raw in rd.messages():
            msg = rd.deserialize(raw, conn.msgtype)
            out["rosbags"][conn.topic] = out["rosbags"].get(conn.topic, 0) + 1
            if conn.topic == "/assembly/sequence":
                out["rosbags_sequence"] = [int(t.strut_id) for t in msg.tasks]
            if conn.topic == "/simulator/installed":
                out["rosbags_installed"] = [int(s) for s in msg.assembled_strut_ids]
    (mcap_file,) = Path(bag).glob("*.mcap")
    with mcap_file.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        out["mcap"] = {channel.topic: 0 for channel in summary.channels.values()}
        for _schema, channel, _message, msg in reader.iter_decoded_messages():
            out["mcap"][channel.topic] = out["mcap"].get(channel.topic, 0) + 1
            if channel.topic == "/assembly/sequence":
                out["mcap_sequence"] = [int(t.strut_id) for t in msg.tasks]
            if channel.topic == "/simulator/installed":
                out["mcap_installed"] = [int(s) for s in msg.assembled_strut_ids]
    out["blocked_modules_loaded"] = sorted(m for m in sys.modules if m.startswith(BLOCKED))
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
