"""Network tests in network namespaces (root only; skipped with the reason otherwise).

(a) Nothing leaves the machine by default: in a fresh namespace with ``lo`` and a
    non-loopback veth interface (address, multicast route -- DDS *could* use it), a real
    planner node and a client call it with the project's default environment
    (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), and two Zenoh peers with the
    project's loopback settings exchange samples: 0 packets go out of the veth. A
    positive control (``SUBNET`` discovery / Zenoh multicast scouting) shows the counter
    does see such traffic.
(b) Across hosts: two namespaces ("hosts") joined by a veth pair (10.231.0.1/24 and
    10.231.0.2/24), the planner in one, the client in the other, discovery over that link
    only; the PlanTrajectory call across the link succeeds.

Only addresses inside our own namespaces are used; nothing is sent anywhere else.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest
from netns import namespace, require_netns, veth, wait_link_up
from ros_helpers import Processes, require_ros

require_ros()
pytestmark = [pytest.mark.ros]

HERE = Path(__file__).resolve().parent
CLIENT = HERE / "plan_client.py"
ZENOH_PEER = HERE / "zenoh_peer.py"
PLANNER = ["-m", "truss_assembly.nodes.planner", "--ros-args", "-p", "robot_id:=1",
           "-r", "__ns:=/robot_1"]


@pytest.fixture(autouse=True)
def _netns_available():
    require_netns()


def _no_ipv6(ns):
    """IPv6 autoconfiguration would make the kernel itself send router solicitations and
    MLD reports on a new link; switch it off so the counters see only our processes."""
    for key in ("all", "default"):
        ns.run(["sysctl", "-q", "-w", f"net.ipv6.conf.{key}.disable_ipv6=1"], check=True)


def _procs(ros_env, tmp_path, name, **extra):
    env = dict(ros_env, **extra)
    env["PYTHONPATH"] = str(HERE.parent) + (":" + env["PYTHONPATH"]
                                            if env.get("PYTHONPATH") else "")
    d = tmp_path / name
    d.mkdir()
    return Processes(env, d)


def _run_planner_and_client(server_ns, client_ns, server_procs, client_procs,
                            timeout_s=60.0):
    planner = server_procs.start(server_ns.command([sys.executable, *PLANNER]), name="planner")
    client = client_procs.start(client_ns.command([sys.executable, str(CLIENT), "1",
                                                   str(timeout_s)]), name="client")
    try:
        client.popen.wait(timeout=timeout_s + 15)
    except Exception:
        pass
    out = client.output()
    return planner, client, out


@pytest.fixture
def one_host():
    """A namespace with lo and veth 'lana' (10.231.1.1/24, multicast route), whose peer
    end sits in a second namespace that only absorbs what is sent."""
    with namespace("h") as host, namespace("s") as sink:
        _no_ipv6(host)
        _no_ipv6(sink)
        a, b = veth(host, sink, "10.231.1.1/24", "10.231.1.2/24", name="lan")
        assert wait_link_up(host, a) and wait_link_up(sink, b)
        time.sleep(0.3)
        yield host, a


def test_dds_default_env_sends_nothing_off_loopback(one_host, ros_env, tmp_path):
    host, ifname = one_host
    assert ros_env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    procs = _procs(ros_env, tmp_path, "dds")
    before = host.counters(ifname)
    try:
        planner, client, out = _run_planner_and_client(host, host, procs, procs)
        assert "RESULT success=True" in out, out + planner.output()
        after = host.counters(ifname)
    finally:
        procs.close()
    assert after["tx_packets"] - before["tx_packets"] == 0, (before, after)
    assert after["tx_bytes"] - before["tx_bytes"] == 0


def test_dds_subnet_discovery_is_seen_by_the_counter(one_host, ros_env, tmp_path):
    """Positive control: with SUBNET discovery DDS multicasts on the veth."""
    host, ifname = one_host
    procs = _procs(ros_env, tmp_path, "dds_subnet", ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET")
    before = host.counters(ifname)
    try:
        planner, client, out = _run_planner_and_client(host, host, procs, procs)
        assert "RESULT success=True" in out, out + planner.output()
        after = host.counters(ifname)
    finally:
        procs.close()
    assert after["tx_packets"] - before["tx_packets"] > 0, (before, after)


def _zenoh_pair(host, procs, scouting: bool):
    extra = ["scout"] if scouting else []
    sub = procs.start(host.command([sys.executable, str(ZENOH_PEER), "sub", "17447", "0",
                                    "6", *extra]), name="zsub")
    assert sub.wait_for_output("READY", 20), sub.output()
    pub = procs.start(host.command([sys.executable, str(ZENOH_PEER), "pub", "17448",
                                    "17447", "3", *extra]), name="zpub")
    pub.popen.wait(timeout=30)
    got = sub.wait_for_output("GOT 5", 10)
    return sub, pub, got


def test_zenoh_loopback_config_sends_nothing_off_loopback(one_host, ros_env, tmp_path):
    host, ifname = one_host
    procs = _procs(ros_env, tmp_path, "zenoh")
    before = host.counters(ifname)
    try:
        sub, pub, got = _zenoh_pair(host, procs, scouting=False)
        assert got, sub.output() + pub.output()
        after = host.counters(ifname)
    finally:
        procs.close()
    assert after["tx_packets"] - before["tx_packets"] == 0, (before, after)


def test_zenoh_multicast_scouting_is_seen_by_the_counter(one_host, ros_env, tmp_path):
    """Positive control: Zenoh's multicast scouting (its default) goes out of the veth."""
    host, ifname = one_host
    procs = _procs(ros_env, tmp_path, "zenoh_scout")
    before = host.counters(ifname)
    try:
        _zenoh_pair(host, procs, scouting=True)
        after = host.counters(ifname)
    finally:
        procs.close()
    assert after["tx_packets"] - before["tx_packets"] > 0, (before, after)


@pytest.mark.parametrize("mode", ["subnet", "static_peers"])
def test_plan_trajectory_across_two_hosts(ros_env, tmp_path, mode):
    """Planner on host A (10.231.0.1), client on host B (10.231.0.2), one veth link."""
    with namespace("a") as host_a, namespace("b") as host_b:
        _no_ipv6(host_a)
        _no_ipv6(host_b)
        ia, ib = veth(host_a, host_b, "10.231.0.1/24", "10.231.0.2/24", name="wan")
        assert wait_link_up(host_a, ia) and wait_link_up(host_b, ib)
        base = {"subnet": dict(ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET"),
                "static_peers": dict(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")}[mode]
        pa = _procs(ros_env, tmp_path, f"host_a_{mode}", **base,
                    **({"ROS_STATIC_PEERS": "10.231.0.2"} if mode == "static_peers" else {}))
        pb = _procs(ros_env, tmp_path, f"host_b_{mode}", **base,
                    **({"ROS_STATIC_PEERS": "10.231.0.1"} if mode == "static_peers" else {}))
        before = host_a.counters(ia)
        try:
            planner, client, out = _run_planner_and_client(host_a, host_b, pa, pb)
            after = host_a.counters(ia)
            assert "RESULT success=True" in out, out + "\n--- planner:\n" + planner.output()
        finally:
            pa.close()
            pb.close()
        # the call went over the link: the planner's host sent and received on it
        assert after["tx_packets"] > before["tx_packets"]
        assert after["rx_packets"] > before["rx_packets"]


@pytest.mark.slow
def test_cell_run_across_two_hosts(ros_env, tmp_path):
    """The whole paper-case run spread over two "hosts" (namespaces joined by one veth,
    10.231.2.1/24 and 10.231.2.2/24, SUBNET discovery: the veth is each namespace's only
    non-loopback link): the three planners on host A, started with the command lines
    ``truss-cell run`` would use; ``truss-cell run --skip planner`` (recorder, simulator,
    sequencer, coordinator, markers) on host B. The run completes and its bag passes the
    same checks as the one-host end-to-end run."""
    import shutil

    import yaml
    from run_checks import (
        check_bag_assembly,
        check_published_equals_recorded,
        check_third_party_readers,
    )

    cfg_dir = tmp_path / "config"
    shutil.copytree(HERE.parent / "config", cfg_dir)
    config = cfg_dir / "cell.yaml"
    raw = yaml.safe_load(config.read_text())     # slower sim time: two hosts, loaded CPU
    raw["simulator"]["ros__parameters"]["sim"]["rate"] = 100.0
    raw["coordinator"]["ros__parameters"]["coordination"]["dispatch_margin_s"] = 200.0
    config.write_text(yaml.safe_dump(raw, sort_keys=False))
    out = tmp_path / "run"
    with namespace("a") as host_a, namespace("b") as host_b:
        _no_ipv6(host_a)
        _no_ipv6(host_b)
        ia, ib = veth(host_a, host_b, "10.231.2.1/24", "10.231.2.2/24", name="lnk")
        assert wait_link_up(host_a, ia) and wait_link_up(host_b, ib)
        pa = _procs(ros_env, tmp_path, "host_a", ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET")
        pb = _procs(ros_env, tmp_path, "host_b", ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET")
        before = host_a.counters(ia)
        try:
            planners = [pa.start(host_a.command([
                sys.executable, "-m", "truss_assembly.nodes.planner", "--ros-args",
                "--params-file", str(config), "-p", f"config_file:={config}",
                "-r", "__node:=planner", "-r", f"__ns:=/robot_{r}", "-p", f"robot_id:={r}"]),
                name=f"planner_{r}") for r in (1, 2, 3)]
            run = pb.start(host_b.command([
                sys.executable, "-m", "truss_assembly.cli", "run", "--config", str(config),
                "--out", str(out), "--seed", "1", "--timeout", "240", "--skip", "planner",
                "--no-report", "--quiet"]), name="run")
            try:
                rc = run.popen.wait(timeout=300)
            except Exception:
                rc = None
            after = host_a.counters(ia)
            msg = run.output()[-3000:] + "".join(
                f"\n--- planner_{i}:\n" + p.output()[-1500:] for i, p in enumerate(planners, 1))
            assert rc == 0, msg
            assert all(p.poll() is None for p in planners), msg   # served to the end
        finally:
            pb.close()
            pa.close()
    # no planner ran on host B; the plans crossed the link
    assert not list((out / "logs").glob("planner_*.log"))
    assert after["tx_packets"] - before["tx_packets"] > 100, (before, after)
    assert after["rx_packets"] - before["rx_packets"] > 100, (before, after)
    check_bag_assembly(out, config, [1, 2, 3], 24)
    check_published_equals_recorded(out)
    check_third_party_readers(out, 24)
