"""``truss-cell campaign``: seeded in-process missions on Dask (a LocalCluster, and a
``dask scheduler`` + ``dask worker`` processes started here on loopback).

Missions are the Monte Carlo's random scenarios made small (1-3 struts, 2-3 robots,
coarse verification step) so that 40 of them take seconds; the planner budget is
generous (2 s for plans that take ~0.05 s) so that a mission's result does not depend
on machine load and two runs can be compared row by row. Frame: LVLH; SI units.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from truss_assembly.campaign.cases import run_campaign_case
from truss_assembly.campaign.results import ResultsFile, read_rows
from truss_assembly.campaign.spec import load_spec
from truss_assembly.core.errors import UserError

REPO = Path(__file__).resolve().parents[1]
DASK = Path(sys.executable).parent / "dask"
SMALL = {"robots_max": [3], "struts_min": [1], "struts_max": [1, 2], "obstacles_max": [1],
         "blocking_max": [1], "planner_time_budget_s": [2.0], "verify_step_s": [1.0]}
# wall times and the worker differ between runs; everything else is the mission's
RUN_DEPENDENT = ("wall_s", "plan_wall_s", "verify_wall_s", "sequence_wall_s", "worker")
ENV = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")


def write_spec(folder: Path, grid: dict, first: int = 300, count: int = 20,
               mode: str = "scenario", **extra) -> Path:
    path = folder / "spec.yaml"
    path.write_text(yaml.safe_dump({"mode": mode, "seeds": {"first": first, "count": count},
                                    "grid": grid, **extra}))
    return path


def campaign(spec: Path, out: Path, *args: str, wait: bool = True, timeout: float = 240):
    cmd = [sys.executable, "-m", "truss_assembly.cli", "campaign", str(spec), "--out",
           str(out), *args]
    if not wait:
        return subprocess.Popen(cmd, env=ENV, cwd=out.parent, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, start_new_session=True)
    return subprocess.run(cmd, env=ENV, cwd=out.parent, capture_output=True, text=True,
                          timeout=timeout)


def by_id(rows: list[dict]) -> dict:
    return {r["case_id"]: {k: v for k, v in r.items() if k not in RUN_DEPENDENT}
            for r in rows}


def wait_for_rows(path: Path, n: int, proc, timeout: float = 120) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and len(read_rows(path)) >= n:
            return len(read_rows(path))
        assert proc.poll() is None, proc.stdout.read() if proc.stdout else "ended"
        time.sleep(0.05)
    raise AssertionError(f"fewer than {n} rows after {timeout} s")


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def stop(proc: subprocess.Popen) -> None:
    """End a process started with its own session, and its children."""
    if proc.poll() is None:
        for sig, wait_s in ((signal.SIGTERM, 10), (signal.SIGKILL, 10)):
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                proc.wait(wait_s)
                break
            except subprocess.TimeoutExpired:
                continue
    for stream in (proc.stdout, proc.stderr):
        if stream:
            stream.close()


class ExternalCluster:
    """``dask scheduler`` and ``dask worker`` processes (no nanny: a worker's process is
    the worker), all on 127.0.0.1, started in ``folder``."""

    def __init__(self, folder: Path, n_workers: int = 2):
        self.folder = folder
        self.address = f"tcp://127.0.0.1:{free_port()}"
        self.log = folder / "scheduler.log"
        self.scheduler = self._start("scheduler", [str(DASK), "scheduler", "--host",
                                                   "127.0.0.1", "--port",
                                                   self.address.rsplit(":", 1)[1],
                                                   "--no-dashboard"], self.log)
        self.workers = []
        try:
            for i in range(n_workers):
                self.add_worker(f"w{i}")
            self.wait_for_workers(n_workers)
        except BaseException:
            self.close()
            raise

    def _start(self, name: str, cmd: list[str], log: Path) -> subprocess.Popen:
        return subprocess.Popen(cmd, env=ENV, cwd=self.folder, stdout=open(log, "w"),
                                stderr=subprocess.STDOUT, start_new_session=True)

    def add_worker(self, name: str) -> subprocess.Popen:
        cmd = [str(DASK), "worker", self.address, "--nthreads", "1", "--no-nanny",
               "--no-dashboard", "--host", "127.0.0.1", "--name", name,
               "--local-directory", str(self.folder / name)]
        proc = self._start(name, cmd, self.folder / f"{name}.log")
        self.workers.append(proc)
        return proc

    def wait_for_workers(self, n: int, timeout: float = 90) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.log.read_text().count("Register worker") >= n:
                return
            assert self.scheduler.poll() is None, self.log.read_text()
            time.sleep(0.1)
        raise AssertionError("workers did not register:\n" + self.log.read_text())

    def worker_address(self, name: str) -> str:
        for line in (self.folder / f"{name}.log").read_text().splitlines():
            if "Start worker at:" in line:
                return line.split("Start worker at:")[1].strip()
        raise AssertionError(f"no address in {name}.log")

    def close(self) -> None:
        for proc in self.workers + [self.scheduler]:
            stop(proc)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    c = ExternalCluster(tmp_path_factory.mktemp("dask"))
    try:
        yield c
    finally:
        c.close()


# ------------------------------------------------------------------------ spec, rows
def test_spec_errors_are_one_line_and_name_the_field(tmp_path):
    cases = [({"mode": "cell", "seeds": {"first": 0, "count": 0}}, "seeds.count"),
             ({"mode": "swarm", "seeds": {"first": 0, "count": 1}}, "mode"),
             ({"seeds": {"first": 0, "count": 1}}, "mode"),
             ({"mode": "cell", "seeds": {"first": 0, "count": 1}, "grids": {}}, "grids"),
             ({"mode": "cell", "seeds": {"first": 0, "count": 1},
               "grid": {"cell.num_robots": [3, 5]}}, "grid.cell.num_robots"),
             ({"mode": "cell", "seeds": {"first": 0, "count": 1},
               "grid": {"aco.no_such": [1]}}, "grid.aco.no_such"),
             ({"mode": "cell", "seeds": {"first": 0, "count": 1},
               "grid": {"coordination.base_seed": [1]}}, "grid.coordination.base_seed"),
             ({"mode": "scenario", "seeds": {"first": 0, "count": 1},
               "grid": {"orbit.eccentricity": [0.1]}}, "grid.orbit.eccentricity"),
             ({"mode": "scenario", "seeds": {"first": 0, "count": 1},
               "grid": {"struts_max": [1, 1]}}, "grid.struts_max"),
             ({"mode": "scenario", "seeds": {"first": 0, "count": 1},
               "grid": {"e_max": [1.5]}}, "grid.e_max"),
             ({"mode": "scenario", "seeds": {"first": 0, "count": 1},
               "config": "missing.yaml"}, "file")]
    for data, field in cases:
        path = tmp_path / "bad.yaml"
        path.write_text(yaml.safe_dump(data))
        with pytest.raises(UserError) as err:
            load_spec(path)
        assert err.value.field == field, (data, str(err.value))
        assert "\n" not in str(err.value)
    proc = campaign(path, tmp_path / "out")
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith("truss-cell: error:") and \
        len(proc.stderr.strip().splitlines()) == 1


def test_case_ids_are_stable_and_distinct(tmp_path):
    spec = load_spec(write_spec(tmp_path, SMALL, count=5))
    ids = [c.case_id for c in spec.cases()]
    assert len(ids) == len(set(ids)) == 10
    assert ids == [c.case_id for c in load_spec(tmp_path / "spec.yaml").cases()]
    other = load_spec(write_spec(tmp_path, {**SMALL, "struts_max": [2, 4]}, count=5))
    assert set(ids) & {c.case_id for c in other.cases()} == {
        c.case_id for c in spec.cases() if dict(c.point)["struts_max"] == 2}
    shifted = load_spec(write_spec(tmp_path, SMALL, first=302, count=5))
    assert len(set(ids) & {c.case_id for c in shifted.cases()}) == 6     # seeds 302-304


def test_cell_case_row_is_read_back_from_the_run(tmp_path):
    """A cell-mode case: the config's cell with a 2-SVE truss, a changed orbit and plume;
    the row's values come from the run's objects (the robot count from its depots, e from
    its Orbit, the plume from its PlannerOptions, the truss name from the Truss)."""
    from truss_assembly.core.truss import load_truss

    truss = load_truss(REPO / "config" / "trusses" / "paper_case.yaml")
    (tmp_path / "two.yaml").write_text(yaml.safe_dump(truss.subset(["a", "b"], "two_sves")
                                                      .to_dict()))
    spec = load_spec(write_spec(tmp_path, {"cell.truss_file": [str(tmp_path / "two.yaml")],
                                           "orbit.eccentricity": [0.2],
                                           "robots.plume_length_m": [6.0],
                                           "aco.iterations": [10]},
                                mode="cell", first=4, count=1,
                                config=str(REPO / "config" / "cell.yaml")))
    row = run_campaign_case(spec.cases()[0], worker="here")
    assert row["error"] == "" and row["completed"] == "true", row
    assert (row["robots"], row["truss"], row["struts_total"]) == ("3", "two_sves", "11")
    assert float(row["orbit.eccentricity"]) == float(row["orbit_e"]) == 0.2
    assert float(row["robots.plume_length_m"]) == 6.0 and row["aco.iterations"] == "10"
    assert row["sequencer_seed"] == row["plan_seed"] == row["seed"] == "4"
    assert int(row["transfers"]) >= 11 and float(row["delta_v_mps"]) > 0
    assert row["violations"] == "0" and row["worker"] == "here"
    # the execution model's prediction of the same mission, beside the executed makespan:
    # the same sequence solved again from the case's cell, predicted again
    from truss_assembly.campaign.parameters import with_overrides
    from truss_assembly.core.cell_run import mission_tasks, prepare_cell
    from truss_assembly.core.config import load_cell_config
    from truss_assembly.core.sequencing import Sequencer
    from truss_assembly.core.sequencing.execution import ExecutionModel

    cfg = with_overrides(load_cell_config(REPO / "config" / "cell.yaml"),
                         {"cell.truss_file": str(tmp_path / "two.yaml"), "aco.iterations": 10,
                          "orbit.eccentricity": 0.2, "robots.plume_length_m": 6.0})
    setup = prepare_cell(cfg, seed=4)
    again = Sequencer(setup.sequencer_options).solve(setup.truss, setup.fleet, seed=4)
    model = ExecutionModel.of_cell(setup.planner_options, setup.coordination_options)
    predicted = model.predict(mission_tasks(setup.truss, again, setup.origin_m), setup.depots)
    assert float(row["predicted_makespan_s"]) == pytest.approx(predicted.makespan_s,
                                                               rel=1e-12)
    assert float(row["predicted_makespan_s"]) > again.assembly_time_s
    assert float(row["makespan_s"]) > 0


def test_flown_case_row_reads_the_dispersions_back_from_its_simulation(tmp_path):
    """A flown scenario case with a grid value for the burn-magnitude dispersion: the row's
    flown_* columns are what the mission's Simulation flew with (Basilisk, J2, the grid's
    2.5 % and the other 1-sigma values, the case's seed), not the spec's text."""
    spec = load_spec(write_spec(tmp_path, {**SMALL, "struts_max": [1], "execution": ["flown"],
                                           "burn_magnitude_sigma": [0.025]},
                                first=7, count=1))
    row = run_campaign_case(spec.cases()[0], worker="here")
    assert row["error"] == "" and row["completed"] == "true", row
    assert (row["flown_propagator"], row["flown_j2"]) == ("basilisk", "true")
    assert float(row["flown_burn_magnitude_sigma"]) == float(row["burn_magnitude_sigma"]) \
        == 0.025
    assert float(row["flown_burn_pointing_sigma_rad"]) == pytest.approx(0.0174533)
    assert (float(row["flown_nav_position_sigma_m"]),
            float(row["flown_nav_velocity_sigma_mps"])) == (0.05, 0.001)
    assert row["flown_dispersion_seed"] == row["seed"] == "7"
    assert float(row["nominal_delta_v_mps"]) > 0 and row["violations"] == "0"


def test_a_torn_last_line_is_dropped(tmp_path):
    results = ResultsFile(tmp_path / "results.csv", ["case_id", "seed"])
    assert results.open() == {}
    results.append({"case_id": "a", "seed": "1"})
    results.append({"case_id": "b", "seed": "2"})
    with open(results.path, "ab") as fh:
        fh.write(b"c,3")                              # killed mid-row
    assert sorted(results.open()) == ["a", "b"] and results.dropped_torn_line
    assert results.path.read_text() == "case_id,seed\na,1\nb,2\n"
    with pytest.raises(UserError):
        ResultsFile(results.path, ["case_id", "other"]).open()


# ------------------------------------------------------------------------ on clusters
@pytest.mark.slow
def test_local_cluster_resumed_and_scheduler_give_the_same_40_rows(tmp_path, cluster):
    """40 missions (20 seeds x 2 grid points) on a 2-worker LocalCluster, terminated part
    way (SIGTERM, as Ctrl-C: exit 130, its workers ended) and run again (the done cases
    skipped); then on the dask scheduler + 2 workers: the same 40 rows."""
    psutil = pytest.importorskip("psutil")
    spec = write_spec(tmp_path, SMALL)
    local = tmp_path / "local"
    proc = campaign(spec, local, "--workers", "2", wait=False)
    try:
        wait_for_rows(local / "results.csv", 2, proc)
        children = psutil.Process(proc.pid).children(recursive=True)
        assert len(children) >= 2                     # the LocalCluster's workers
        proc.send_signal(signal.SIGTERM)
        output, _ = proc.communicate(timeout=60)
    finally:
        stop(proc)
    assert proc.returncode == 130, output
    _gone, alive = psutil.wait_procs(children, timeout=15)
    assert not alive, [p.cmdline() for p in alive]
    first = read_rows(local / "results.csv")
    assert 2 <= len(first) < 40
    assert f"{len(first)} of 40 missions in results.csv" in (local / "summary.md").read_text()

    again = campaign(spec, local, "--workers", "2")
    assert again.returncode == 0, again.stdout + again.stderr
    assert f"{len(first)} of 40 cases already in" in again.stdout
    rows_local = read_rows(local / "results.csv")
    assert rows_local[:len(first)] == first

    remote = campaign(spec, tmp_path / "remote", "--scheduler", cluster.address)
    assert remote.returncode == 0, remote.stdout + remote.stderr
    rows_remote = read_rows(tmp_path / "remote" / "results.csv")
    assert len(rows_local) == len(rows_remote) == 40
    assert by_id(rows_local) == by_id(rows_remote)
    assert all(r["completed"] == "true" and not r["error"] for r in rows_local)
    assert len({r["worker"] for r in rows_remote}) == 2
    assert not {r["worker"] for r in rows_local} & {r["worker"] for r in rows_remote}
    summary = (local / "summary.md").read_text()
    assert "| 40 | 40 | 100.0 % |" in summary
    for png in ("summary_outcomes.png", "summary_distributions.png"):
        assert (local / png).stat().st_size > 10_000
        assert f"]({png})" in summary


@pytest.mark.slow
def test_a_killed_worker_loses_no_result(tmp_path):
    """SIGKILL one of two workers mid-campaign: its case runs again on the other worker;
    all 40 rows are there, each once."""
    dask_dir = tmp_path / "dask"
    dask_dir.mkdir()
    external = ExternalCluster(dask_dir)
    try:
        spec = write_spec(tmp_path, {**SMALL, "struts_min": [2], "struts_max": [2, 3]})
        out = tmp_path / "out"
        proc = campaign(spec, out, "--scheduler", external.address, wait=False)
        try:
            killed = external.worker_address("w0")
            wait_for_rows(out / "results.csv", 4, proc)
            # kill w0 once it has delivered a row (a worker slow to start may not have yet):
            # it dies mid-campaign, with work done and work in hand
            deadline = time.monotonic() + 120
            while killed not in {r["worker"] for r in read_rows(out / "results.csv")}:
                assert time.monotonic() < deadline and proc.poll() is None
                time.sleep(0.02)
            at_kill = len(read_rows(out / "results.csv"))
            os.kill(external.workers[0].pid, signal.SIGKILL)
            output, _ = proc.communicate(timeout=240)
        finally:
            stop(proc)
        assert proc.returncode == 0, output
        rows = read_rows(out / "results.csv")
        ids = [r["case_id"] for r in rows]
        assert len(ids) == len(set(ids)) == 40
        assert {c.case_id for c in load_spec(spec).cases()} == set(ids)
        assert all(r["completed"] == "true" and not r["error"] for r in rows)
        assert at_kill < 40 and killed in {r["worker"] for r in rows[:at_kill]}
        # (a row gathered just before the kill may be written just after it)
        assert killed not in {r["worker"] for r in rows[at_kill + 2:]}
    finally:
        external.close()


@pytest.mark.slow
def test_a_result_lost_after_it_was_handed_out_is_written_when_computed_again(tmp_path):
    """The race behind a CI failure: a case finished on w0 and was handed out by
    as_completed, then w0 died before the driver read it (the future turns 'lost').
    The driver waits for the scheduler's recomputation on w1 and writes the row, instead
    of counting the case as cancelled by the cluster."""
    from distributed import Client, as_completed

    from truss_assembly.campaign.cases import columns
    from truss_assembly.campaign.results import ResultsFile
    from truss_assembly.campaign.runner import CampaignOutcome, Progress, _collect, run_on_worker

    dask_dir = tmp_path / "dask"
    dask_dir.mkdir()
    external = ExternalCluster(dask_dir)
    client = Client(external.address, timeout="20s")
    try:
        spec = load_spec(write_spec(tmp_path, {**SMALL, "struts_max": [1]}, count=1))
        case = spec.cases()[0]
        doomed = external.worker_address("w0")
        fut = client.submit(run_on_worker, case, key="lost-case", workers=[doomed],
                            allow_other_workers=True)
        pending = as_completed([fut])
        deadline = time.monotonic() + 120
        while not pending.has_ready():              # handed out, not read yet
            assert time.monotonic() < deadline
            time.sleep(0.01)
        assert fut.status == "finished"
        os.kill(external.workers[0].pid, signal.SIGKILL)
        while fut.status == "finished":             # the scheduler tells the client
            assert time.monotonic() < deadline
            time.sleep(0.005)
        results = ResultsFile(tmp_path / "results.csv", columns(spec.grid_names))
        results.open()
        outcome = CampaignOutcome()
        _collect(client, pending, {fut.key: (fut, case)}, results, outcome,
                 Progress(1, stream=open(os.devnull, "w")), 0)
        assert outcome.lost == 0 and outcome.ran == 1
        rows = read_rows(tmp_path / "results.csv")
        assert [r["case_id"] for r in rows] == [case.case_id]
        assert rows[0]["completed"] == "true" and rows[0]["worker"] != doomed
    finally:
        client.close()
        external.close()


@pytest.mark.slow
def test_a_killed_campaign_resumes_and_reruns_only_failures(tmp_path, cluster):
    """SIGKILL the driver mid-campaign: results.csv stays readable; the next run skips
    the done cases; ``--rerun-failures`` runs only the failed ones (an impossible planner
    budget) again and replaces their rows."""
    spec = write_spec(tmp_path, {**SMALL, "struts_max": [2],
                                 "planner_time_budget_s": [2.0, 1.0e-6]}, count=6)
    out = tmp_path / "out"
    proc = campaign(spec, out, "--scheduler", cluster.address, wait=False)
    try:
        wait_for_rows(out / "results.csv", 2, proc)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        stop(proc)
    first = read_rows(out / "results.csv")
    assert 2 <= len(first) < 12
    again = campaign(spec, out, "--scheduler", cluster.address)
    assert again.returncode == 0, again.stdout + again.stderr
    assert f"{len(first)} of 12 cases already in" in again.stdout
    rows = read_rows(out / "results.csv")
    assert rows[:len(first)] == first and len(rows) == 12
    failed = {r["case_id"] for r in rows if r["completed"] != "true"}
    budgets = {r["case_id"]: r["planner_time_budget_s"] for r in rows}
    assert failed == {cid for cid, b in budgets.items() if b == "1e-06"} and len(failed) == 6
    rerun = campaign(spec, out, "--scheduler", cluster.address, "--rerun-failures")
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    assert "(6 run now, 6 already done, 6 failed)" in rerun.stdout
    after = read_rows(out / "results.csv")
    assert len(after) == 12 and len({r["case_id"] for r in after}) == 12
    kept = [r for r in rows if r["case_id"] not in failed]
    assert after[:6] == kept                            # untouched, not run again
    assert {r["case_id"] for r in after[6:]} == failed
    old = {r["case_id"]: r["wall_s"] for r in rows}
    assert all(r["wall_s"] != old[r["case_id"]] for r in after[6:])    # run again


def test_progress_is_a_bar_on_a_terminal_and_lines_otherwise():
    import io

    from truss_assembly.campaign.runner import Progress

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    log = io.StringIO()
    plain = Progress(40, log, interval_s=0.0, heartbeat_s=1e9)
    for done in (0, 0, 0, 1, 1, 3):
        plain.update(done, 1 if done == 3 else 0, 2)
    plain.update(40, 1, 0, final=True)
    lines = log.getvalue().splitlines()
    assert [line.split(" done")[0] for line in lines] == [
        "campaign: 0/40", "campaign: 1/40", "campaign: 3/40", "campaign: 40/40"]
    assert "(1 failed), 2 running" in lines[2] and "ETA 0:00" in lines[-1]
    assert "ETA ?" in lines[0] and "ETA ?" not in lines[1]
    screen = Terminal()
    bar = Progress(4, screen)
    bar.update(1, 0, 2)
    bar.update(4, 0, 0, final=True)
    assert screen.getvalue().startswith("\r[#######.......................] 1/4 done")
    assert screen.getvalue().count("\n") == 1 and "[" + "#" * 30 + "] 4/4" in screen.getvalue()
