"""Network-namespace helpers for tests that need "other hosts" or a counted interface.

Import as ``from netns import ...`` (pytest puts ``test/`` on ``sys.path``).

Every namespace is created fresh with a unique name (``ta<pid>_<n>``), has ``lo`` up, and
is deleted at the end of its ``with`` block (also on errors), after every process still
running inside it has been killed (``ip netns pids``). Addresses are only ever assigned
inside these namespaces (10.231.x.y/24 by default); nothing is routed to the host's own
network, so no traffic can leave the machine.

``require_netns()``
    Skips the calling test (with the reason) unless we are root with CAP_NET_ADMIN and
    ``ip netns add`` works.
``namespace(tag)``  (context manager) -> :class:`Netns`
``veth(ns_a, ns_b, cidr_a, cidr_b, name)``  a veth pair with one end in each namespace
    (``ns_b`` may equal ``ns_a``: both ends in one namespace), up, with addresses and a
    multicast route (224.0.0.0/4) on each addressed end, so DDS/Zenoh *could* use it.
``Netns.counters(ifname)`` -> dict of tx/rx packets and bytes (``ip -s -j link``).
``Netns.command(argv)`` -> argv prefixed with ``ip netns exec <name>``.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import signal
import subprocess
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

_COUNTER = itertools.count()


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check,
                          timeout=20)


def netns_unavailable_reason() -> str:
    """'' when network namespaces can be made here, else why not."""
    if os.geteuid() != 0:
        return "network namespace tests need root (CAP_NET_ADMIN)"
    try:
        _ip("-V")
    except (FileNotFoundError, subprocess.CalledProcessError):
        return "the 'ip' command (iproute2) is not installed"
    name = f"taprobe{os.getpid()}"
    try:
        _ip("netns", "add", name)
    except subprocess.CalledProcessError as exc:
        return f"'ip netns add' fails here: {exc.stderr.strip()}"
    _ip("netns", "del", name, check=False)
    return ""


def require_netns() -> None:
    import pytest

    why = netns_unavailable_reason()
    if why:
        pytest.skip(why)


@dataclass
class Netns:
    """A network namespace made by :func:`namespace`."""

    name: str

    def command(self, argv: Sequence[str]) -> list[str]:
        """``argv`` run inside this namespace (``ip netns exec`` execs it: same pid)."""
        return ["ip", "netns", "exec", self.name, *argv]

    def run(self, argv: Sequence[str], **kw) -> subprocess.CompletedProcess:
        return subprocess.run(self.command(argv), capture_output=True, text=True,
                              timeout=kw.pop("timeout", 30), **kw)

    def ip(self, *args: str) -> subprocess.CompletedProcess:
        return _ip("-n", self.name, *args)

    def counters(self, ifname: str) -> dict[str, int]:
        """Packet and byte counters of interface ``ifname`` in this namespace."""
        out = json.loads(_ip("-n", self.name, "-s", "-j", "link", "show", "dev", ifname).stdout)
        st = out[0]["stats64"]
        return {"tx_packets": int(st["tx"]["packets"]), "rx_packets": int(st["rx"]["packets"]),
                "tx_bytes": int(st["tx"]["bytes"]), "rx_bytes": int(st["rx"]["bytes"])}

    def pids(self) -> list[int]:
        res = _ip("netns", "pids", self.name, check=False)
        return [int(p) for p in res.stdout.split()]

    def kill_all(self, grace_s: float = 3.0) -> None:
        """SIGTERM, then SIGKILL, every process still inside the namespace."""
        for sig in (signal.SIGTERM, signal.SIGKILL):
            pids = self.pids()
            if not pids:
                return
            for pid in pids:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, sig)
            deadline = time.monotonic() + grace_s
            while self.pids() and time.monotonic() < deadline:
                time.sleep(0.05)


@contextlib.contextmanager
def namespace(tag: str = "") -> Iterator[Netns]:
    """A fresh namespace with ``lo`` up; killed and deleted on exit."""
    name = f"ta{os.getpid()}_{next(_COUNTER)}{tag}"[:15]
    _ip("netns", "add", name)
    ns = Netns(name)
    try:
        ns.ip("link", "set", "lo", "up")
        yield ns
    finally:
        ns.kill_all()
        _ip("netns", "del", name, check=False)


def veth(ns_a: Netns, ns_b: Netns, cidr_a: str | None, cidr_b: str | None,
         name: str = "veth") -> tuple[str, str]:
    """A veth pair ``<name>a`` (in ``ns_a``) / ``<name>b`` (in ``ns_b``), both up.

    Each end with a CIDR address (e.g. ``10.231.0.1/24``) also gets a multicast route
    (224.0.0.0/4), as a LAN interface would. The pair disappears with its namespaces.
    Returns the two interface names."""
    a, b = f"{name}a", f"{name}b"
    _ip("-n", ns_a.name, "link", "add", a, "type", "veth", "peer", "name", b,
        "netns", ns_b.name)
    for ns, ifname, cidr in ((ns_a, a, cidr_a), (ns_b, b, cidr_b)):
        if cidr:
            ns.ip("addr", "add", cidr, "dev", ifname)
        ns.ip("link", "set", ifname, "up", "multicast", "on")
        if cidr:
            ns.ip("route", "add", "224.0.0.0/4", "dev", ifname)
    return a, b


def wait_link_up(ns: Netns, ifname: str, timeout_s: float = 5.0) -> bool:
    """Wait until ``ifname`` reports operstate UP (veth ends come up asynchronously)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        out = json.loads(ns.ip("-j", "link", "show", "dev", ifname).stdout)
        if out and out[0].get("operstate") == "UP":
            return True
        time.sleep(0.05)
    return False
