"""``truss-cell run`` before it starts anything: it names the config it found, checks it
with the nodes' own core functions (a bad one is one line naming file and field, exit 2)
and ``--dry-run`` lists the processes a run starts. The run itself is test_e2e_cell.py."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from truss_assembly.cli import main
from truss_assembly.commands.run import check_config, process_labels, publish_counts
from truss_assembly.core.config import load_cell_config

REPO = Path(__file__).resolve().parents[1]


def test_dry_run_names_the_config_and_the_processes(capsys):
    assert main(["run", "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"config: {REPO / 'config' / 'cell.yaml'}"
    assert "cell 'paper_case': 3 robots, truss paper_case (24 struts, 7 SVEs), " \
           "crew: pyramid 3, tetrahedron 2" in lines
    assert "would start: recorder, simulator, sequencer, planner_1, planner_2, planner_3, " \
           "coordinator, markers" in lines


def test_check_config_reads_the_limits_the_nodes_use():
    info = check_config(load_cell_config(REPO / "config" / "cell.yaml"))
    lim = info["limits"]
    assert lim.min_separation_m == 2.0 and lim.robot_radius_m == 0.5
    assert [k.label for k in lim.keep_outs] == ["obstacle_1"]
    assert lim.keep_outs[0].radius_m == 1.5
    assert process_labels(2, True)[-1] == "zenoh_bridge"
    assert "zenoh_bridge" not in process_labels(2, False)


def test_publish_counts_sum_the_nodes_lines(tmp_path):
    (tmp_path / "a.log").write_text('x\npublished message counts: {"/t": 3, "/u": 1}\n')
    (tmp_path / "b.log").write_text('published message counts: {"/t": 2}\nnoise\n')
    (tmp_path / "c.txt").write_text('published message counts: {"/t": 100}\n')
    assert publish_counts(tmp_path) == {"/t": 5, "/u": 1}


CELL = "/**:\n  ros__parameters:\n"


@pytest.mark.parametrize("text, field", [
    (CELL + "    cell: {name: x, truss_file: t.yaml, num_robots: 0}\n"
     "    crew: {tetrahedron: 2}\n", "cell.num_robots"),
    (CELL + "    cell: {name: x, truss_file: t.yaml, num_robots: 2}\n"
     "    crew: {pyramid: 3}\n", "crew.pyramid"),
    (CELL + "    cell: {name: x, num_robots: 2}\n    crew: {pyramid: 2}\n"
     "    robots: {depot_positions_m: [0, 0, 0, 9, 0, 0]}\n", "cell.truss_file"),
    (CELL + "    cell: {name: x, truss_file: t.yaml, num_robots: two}\n", "cell.num_robots"),
    (CELL + "    cell: {name: x, truss_file: t.yaml, num_robots: 2}\n    crew: {pyramid: 2}\n"
     "    robots: {depot_positions_m: [0, 0, 0]}\n", "robots.depot_positions_m"),
    (CELL + "    cell: {name: x, truss_file: nowhere.yaml, num_robots: 1}\n"
     "    crew: {pyramid: 1}\n    robots: {depot_positions_m: [0, 0, 0]}\n", "cell.truss_file"),
    ("/**: [1, 2\n", "line 2"),
])
def test_bad_config_is_one_line_and_status_2(tmp_path, capsys, text, field):
    path = tmp_path / "cell.yaml"
    path.write_text(text)
    assert main(["run", "--config", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("truss-cell: error: ") and f": {field}:" in err, err
    assert str(path) in err
    if "nowhere.yaml" in text:                        # and the missing file itself
        assert str(tmp_path / "nowhere.yaml") in err
    assert "\n" not in err
    assert not (tmp_path / "out").exists()          # nothing started, nothing written


def test_console_script_is_installed():
    exe = Path(sys.prefix, "bin", "truss-cell")
    if not exe.exists():
        pytest.skip(f"truss-cell not installed in {sys.prefix} (make install)")
    proc = subprocess.run([str(exe), "run", "--dry-run"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.splitlines()[0] == f"config: {REPO / 'config' / 'cell.yaml'}"
    assert "interfaces truss_assembly_interfaces: importable" in proc.stdout


def test_skip_names_nodes_started_elsewhere():
    from truss_assembly.commands.run import skip_set
    from truss_assembly.commands.supervisor import CellProcesses
    from truss_assembly.core.errors import UserError

    assert skip_set("planner", 3, False) == {"planner"}
    assert skip_set(" planner_2 ,markers", 3, False) == {"planner_2", "markers"}
    assert skip_set("", 3, False) == frozenset()
    with pytest.raises(UserError, match="unknown node"):
        skip_set("planner_4", 3, False)
    with pytest.raises(UserError, match="unknown node"):
        skip_set("zenoh_bridge", 3, False)
    with pytest.raises(UserError, match="recorder"):
        skip_set("recorder", 3, False)
    cell = CellProcesses.__new__(CellProcesses)
    cell.skip, cell.procs = frozenset({"planner"}), []
    assert cell.start("planner_1", "planner") is None and cell.procs == []


def test_run_with_a_bad_skip_is_one_line_exit_2(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "truss_assembly.cli", "run", "--skip",
                           "planer", "--out", str(tmp_path / "r")], capture_output=True,
                          text=True, timeout=60, cwd=REPO)
    assert proc.returncode == 2, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "--skip" in proc.stderr
    assert not (tmp_path / "r").exists()


def _children(pid: int) -> list[int]:
    """Pids whose parent is ``pid`` (from /proc: field 4 of /proc/<pid>/stat)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


@pytest.mark.ros
@pytest.mark.slow
def test_a_signal_that_comes_inside_a_destructor_still_stops_the_run(tmp_path):
    """Ctrl-C / SIGTERM are acted on where the supervisor polls: a ``KeyboardInterrupt``
    raised by the signal handler inside a destructor would be dropped by Python
    ("Exception ignored"), and the run went on to its timeout."""
    import os
    import signal
    import time

    from truss_assembly.commands.supervisor import CellProcesses, StopRequest, Supervisor

    class SignalledInDestructor:
        def __del__(self):
            signal.raise_signal(signal.SIGTERM)       # its handler runs inside __del__

    class Executor:
        def spin_once(self, timeout_sec):
            SignalledInDestructor()                   # created and destroyed at once
            time.sleep(timeout_sec)

    stop = StopRequest()
    previous = signal.signal(signal.SIGTERM, stop.handler)
    try:
        sup = Supervisor(CellProcesses(tmp_path, dict(os.environ), tmp_path / "cell.yaml"), 1,
                         time.monotonic() + 3.0, lambda *a: None, True, stop=stop)
        sup.executor = Executor()
        with pytest.raises(KeyboardInterrupt):
            sup.spin_until(lambda: False, "nothing")
        assert stop.signal_number == signal.SIGTERM
        assert sup.spin_until(lambda: True, "the stop itself")   # raised once only
    finally:
        signal.signal(signal.SIGTERM, previous)


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_ctrl_c_or_sigterm_stops_a_run_and_every_node(tmp_path, sig):
    """Ctrl-C (SIGINT) or SIGTERM to ``truss-cell run`` mid-mission: the run ends
    ("interrupted", exit 1) within seconds, every node process it started is gone, and
    the bag and summary of what happened are written."""
    import json
    import os
    import re
    import signal
    import time

    pytest.importorskip("rclpy")
    pytest.importorskip("truss_assembly_interfaces")
    out = tmp_path / "run"
    env = dict(os.environ)
    env.pop("ROS_DOMAIN_ID", None)                  # the run picks an isolated one
    # SIGINT as a terminal gives it: a test run started in the background of a
    # non-interactive shell inherits SIGINT ignored, and Python then keeps it ignored
    # (the run went on to the end: seen in a local `.ci/run &`)
    proc = subprocess.Popen([sys.executable, "-m", "truss_assembly.cli", "run", "--out",
                             str(out), "--no-report", "--timeout", "200"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    seen = []
    try:
        for line in proc.stdout:                    # until a strut is in
            seen.append(line)
            m = re.match(r"\[\s*(\d+)/24\]", line)
            if m and int(m.group(1)) >= 1:
                break
        assert proc.poll() is None, "".join(seen)
        kids = _children(proc.pid)
        assert len(kids) >= 7, (kids, "".join(seen))   # sequencer, 3 planners, ... recorder
        t0 = time.monotonic()
        proc.send_signal(getattr(signal, sig))
        rest, _ = proc.communicate(timeout=60)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1, rest
    assert "interrupted" in rest, rest
    assert took < 30.0, (took, rest)
    for k in kids:                                  # none left running (zombies reaped)
        stat = Path(f"/proc/{k}/stat")
        assert not stat.exists() or stat.read_text().split()[2] == "Z", f"child {k} alive"
    summary = json.loads((out / "summary.json").read_text())
    assert 0 < summary["struts_assembled"] < 24 and summary["error"] == "interrupted"
