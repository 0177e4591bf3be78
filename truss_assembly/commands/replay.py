"""``truss-cell replay BAG [--rate R] [--loop]``: republish a run's bag on the ROS graph.

Every recorded topic (``/clock`` included) is published again with the CDR bytes of the bag,
unchanged, at the recorded log-time spacing divided by ``--rate``; each topic's publisher
uses the QoS the bag stores for it (``offered_qos_profiles``): transient-local topics
(``/truss/model``, ``/assembly/sequence``) stay latched, so a viewer that joins late still
gets them. The replaying node itself runs on wall time (it does not follow ``/clock``); a
viewer with ``use_sim_time`` follows the replayed ``/clock``.

Like ``ros2 bag play`` but without a rosbag2 install; ``ros2 bag play BAG`` works on the same
bags on a real install.
"""

from __future__ import annotations

import math
import time

from truss_assembly.core.errors import UserError


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "replay", help="republish a run's bag with its original timing and QoS",
        description="Republish the recorded topics of a rosbag2 bag (including /clock) with "
        "their original timing and QoS; latched topics stay latched.")
    p.add_argument("bag", metavar="BAG", help="rosbag2 folder, or a run folder holding bag/")
    p.add_argument("--rate", type=float, default=1.0, metavar="R",
                   help="playback speed factor (2 = twice as fast), > 0 (default 1)")
    p.add_argument("--loop", action="store_true", help="start again at the end, until ^C")
    p.add_argument("--topics", nargs="+", default=None, metavar="TOPIC",
                   help="replay only these topics")
    p.add_argument("--wait-for-subscribers", type=int, default=0, metavar="N",
                   help="before playing, wait until every topic has N subscribers")
    p.add_argument("--wait-timeout", type=float, default=10.0, metavar="S",
                   help="give up waiting for subscribers after S s of wall time (default 10)")
    p.add_argument("--delay", type=float, default=0.0, metavar="S",
                   help="wall-time delay before the first message, s (default 0)")
    p.set_defaults(func=handler)


class BagPlayer:
    """Publishes a bag's messages through ``node`` (see module docstring).

    ``rate``: playback speed factor (> 0). ``topics``: subset to replay (None = all).
    """

    def __init__(self, node, bag, *, rate: float = 1.0, topics=None):
        from truss_assembly import bag as tbag

        self.node = node
        self.info = tbag.bag_info(bag)
        self.bag = self.info.path
        self.rate = float(rate)
        wanted = set(topics) if topics else None
        if wanted is not None and (missing := wanted - set(self.info.topics)):
            raise UserError(self.bag, "topics", f"not in the bag: {', '.join(sorted(missing))}")
        self.publishers = {}
        for name, topic in self.info.topics.items():
            if wanted is not None and name not in wanted:
                continue
            cls = tbag.message_class(topic.msgtype)
            self.publishers[name] = node.create_publisher(
                cls, name, tbag.replay_qos_profile(topic.qos))
        self.published = 0

    def wait_for_subscribers(self, count: int, timeout_s: float) -> bool:
        """Wait (wall time) until every publisher has ``count`` matched subscriptions."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if all(p.get_subscription_count() >= count for p in self.publishers.values()):
                return True
            time.sleep(0.02)
        return False

    def play_once(self) -> int:
        """Publish every message once at the recorded spacing / rate; returns the count."""
        from truss_assembly import bag as tbag

        start_wall = None
        first_ns = None
        n = 0
        for msg in tbag.read_messages(self.bag, topics=list(self.publishers)):
            if first_ns is None:
                first_ns, start_wall = msg.t_ns, time.monotonic()
            due = start_wall + (msg.t_ns - first_ns) * 1e-9 / self.rate
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            self.publishers[msg.topic].publish(msg.data)
            n += 1
        self.published += n
        return n

    def wait_acked(self, timeout_s: float = 5.0) -> None:
        """Wait until reliable subscribers acknowledged everything (bounded)."""
        from rclpy.duration import Duration

        for pub in self.publishers.values():
            pub.wait_for_all_acked(Duration(seconds=timeout_s))


def handler(args) -> int:
    if not (math.isfinite(args.rate) and args.rate > 0):
        raise UserError("--rate", "value", f"must be a positive number, got {args.rate}")
    if args.wait_for_subscribers < 0 or args.wait_timeout < 0 or args.delay < 0:
        raise UserError("replay", "options", "counts and times must be >= 0")
    from truss_assembly.bag import resolve_bag

    bag = resolve_bag(args.bag)  # user errors before ROS starts
    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init()
    node = None
    try:
        node = rclpy.create_node("truss_replay")
        player = BagPlayer(node, bag, rate=args.rate, topics=args.topics)
        if args.wait_for_subscribers and not player.wait_for_subscribers(
                args.wait_for_subscribers, args.wait_timeout):
            node.get_logger().warning(
                f"not every topic has {args.wait_for_subscribers} subscribers after "
                f"{args.wait_timeout} s; playing anyway")
        if args.delay:
            time.sleep(args.delay)
        while True:
            player.play_once()
            if not args.loop:
                break
        player.wait_acked()
        print(f"replayed {player.published} messages on {len(player.publishers)} topics "
              f"from {bag}")
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
