"""The campaign driver on Dask (``distributed``): cases to workers, rows to results.csv.

:func:`run_campaign` runs the cases of a :class:`~truss_assembly.campaign.spec.
CampaignSpec` that ``OUT/results.csv`` does not hold yet (with ``rerun_failures``, also
those whose row failed: their rows are replaced), each as one Dask task running
:func:`~truss_assembly.campaign.cases.run_campaign_case` in a worker process, and appends
each row as its task finishes (:mod:`~truss_assembly.campaign.results`); at the end, or
when interrupted, it writes ``OUT/summary.md`` (:mod:`~truss_assembly.campaign.summary`).

The cluster: by default a ``LocalCluster`` on this machine -- ``workers`` processes with
one thread each, scheduler and workers on 127.0.0.1 only, no dashboard; or, with
``scheduler="tcp://HOST:PORT"``, an existing cluster (its workers need this package and
the spec's files at the same paths).

Losing a worker loses no result: a case whose worker dies is run again on another
worker by the scheduler (each task is submitted with ``retries``, and the LocalCluster's
scheduler allows ``retries + 1`` worker deaths per task before it gives up -- an existing
scheduler uses its own ``distributed.scheduler.allowed-failures``, 3 by default). A
task's result reaches the driver once, and the driver writes each case id once; a result
lost with its worker after it finished (before the driver read it) is waited for again.
"""

from __future__ import annotations

import logging
import os
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

from truss_assembly.campaign.cases import columns, failed, run_campaign_case
from truss_assembly.campaign.results import ResultsFile
from truss_assembly.campaign.spec import CampaignCase, CampaignSpec, point_label
from truss_assembly.campaign.summary import write_summary
from truss_assembly.core.errors import UserError


def run_on_worker(case: CampaignCase) -> dict[str, str]:
    """The Dask task: one case, its row naming the worker that ran it."""
    from distributed import get_worker

    from truss_assembly.machine import keep_freed_memory

    keep_freed_memory()            # as truss-cell does in-process (the planner's temporaries)
    return run_campaign_case(case, worker=str(get_worker().address))


@dataclass
class CampaignOutcome:
    """What :func:`run_campaign` did: the rows of the spec's cases (case id -> row,
    results.csv's), how many ran now, were skipped (already done) or lost (cancelled by
    the cluster: run them again), the summary's path and the wall time (s)."""

    rows: dict = field(default_factory=dict)
    ran: int = 0
    skipped: int = 0
    lost: int = 0
    summary: Path | None = None
    wall_s: float = 0.0

    @property
    def failed(self) -> list[dict]:
        return [r for r in self.rows.values() if failed(r)]


class Progress:
    """done / failed / running with an ETA: a bar redrawn in place on a terminal; plain
    lines otherwise -- when the counts changed (at most one per ``interval_s``), and every
    ``heartbeat_s`` while nothing finishes."""

    def __init__(self, total: int, stream=None, interval_s: float = 2.0,
                 heartbeat_s: float = 30.0):
        self.total = total
        self.stream = stream or sys.stdout
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.interval_s = interval_s
        self.heartbeat_s = heartbeat_s
        self.t0 = time.monotonic()
        self.last_line = -1e9
        self.last_counts = None
        self.last_text = ""

    def text(self, done: int, n_failed: int, running: int) -> str:
        elapsed = time.monotonic() - self.t0
        eta = "?" if not done else _clock(elapsed / done * (self.total - done))
        head = f"{done}/{self.total} done ({n_failed} failed), {running} running, " \
               f"{_clock(elapsed)} elapsed, ETA {eta if done < self.total else '0:00'}"
        if not self.tty:
            return "campaign: " + head
        width = 30
        filled = int(width * done / self.total) if self.total else width
        return f"[{'#' * filled}{'.' * (width - filled)}] {head}"

    def update(self, done: int, n_failed: int, running: int, final: bool = False) -> None:
        """Show the counts (``done`` includes the failed ones and those done before)."""
        running = min(running, self.total - done)      # (polled less often than done)
        text = self.text(done, n_failed, running)
        now = time.monotonic()
        if self.tty:
            self.stream.write("\r" + text.ljust(len(self.last_text)) + ("\n" if final else ""))
            self.stream.flush()
        else:
            changed = (done, n_failed, running) != self.last_counts
            since = now - self.last_line
            if final or (changed and since >= self.interval_s) or since >= self.heartbeat_s:
                self.stream.write(text + "\n")
                self.stream.flush()
                self.last_line = now
                self.last_counts = (done, n_failed, running)
        self.last_text = text


def _clock(seconds: float) -> str:
    minutes, secs = divmod(int(round(seconds)), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"


def _error_row(case: CampaignCase, text: str) -> dict[str, str]:
    return {"case_id": case.case_id, "mode": case.mode, "point": case.point_label,
            "seed": str(case.seed), "completed": "false", "error": " ".join(text.split())}


def _connect(workers: int | None, scheduler: str | None, retries: int):
    """(client, cluster or None): a loopback LocalCluster, or a client of ``scheduler``."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        if not scheduler.startswith(("tcp://", "tls://")):
            raise UserError("--scheduler", scheduler, "expected tcp://HOST:PORT")
        try:
            client = Client(scheduler, timeout="20s")
        except OSError as exc:
            raise UserError("--scheduler", scheduler, f"cannot connect ({exc})") from None
        try:
            client.wait_for_workers(1, timeout=60)
        except TimeoutError:
            client.close()
            raise UserError("--scheduler", scheduler, "no worker joined in 60 s") from None
        return client, None
    if workers is not None and workers < 1:
        raise UserError("--workers", str(workers), "expected at least 1")
    n = workers or os.cpu_count() or 1
    # the scheduler of a LocalCluster lives in this process: its config applies
    with dask.config.set({"distributed.scheduler.allowed-failures": retries + 1}):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               host="127.0.0.1", scheduler_port=0, dashboard_address=None,
                               silence_logs=logging.ERROR)
    return Client(cluster), cluster


def run_campaign(spec: CampaignSpec, out_dir: str | Path, workers: int | None = None,
                 scheduler: str | None = None, rerun_failures: bool = False,
                 retries: int = 2, stream=None) -> CampaignOutcome:
    """Run the campaign (module doc); ``stream`` gets the progress (default stdout)."""
    # numpy's BLAS in each worker: one thread (the workers are the parallelism)
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(name, "1")
    wall = time.monotonic()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cases = spec.cases()
    results = ResultsFile(out_dir / "results.csv", columns(spec.grid_names))
    stored = results.open()
    wanted = {c.case_id for c in cases}
    if rerun_failures:
        again = {cid for cid, row in stored.items() if cid in wanted and failed(row)}
        if again:
            results.rewrite([r for cid, r in stored.items() if cid not in again])
            stored = {cid: r for cid, r in stored.items() if cid not in again}
    todo = [c for c in cases if c.case_id not in stored]
    outcome = CampaignOutcome(rows={c.case_id: stored[c.case_id] for c in cases
                                    if c.case_id in stored},
                              skipped=len(cases) - len(todo))
    stream = stream or sys.stdout
    if outcome.skipped:
        stream.write(f"campaign: {outcome.skipped} of {len(cases)} cases already in "
                     f"{results.path}, {len(todo)} to run\n")
    try:
        if todo:
            _run(todo, results, outcome, workers, scheduler, retries, stream,
                 done_before=outcome.skipped, total=len(cases))
    finally:
        outcome.wall_s = time.monotonic() - wall
        rows = [outcome.rows[c.case_id] for c in cases if c.case_id in outcome.rows]
        notes = [f"mode {spec.mode}, config `{_shown(spec.config_path)}`, seeds "
                 f"{spec.first_seed} .. "
                 f"{spec.first_seed + spec.seed_count - 1}, grid: "
                 + (", ".join(f"{n} {list(v)}" for n, v in spec.grid) or "none"),
                 f"{len(rows)} of {len(cases)} missions in results.csv"
                 + (f" ({len(cases) - len(rows)} not run yet)" if len(rows) < len(cases)
                    else ""),
                 f"this run: {outcome.ran} missions in {outcome.wall_s:.1f} s wall, "
                 f"{outcome.skipped} already done"]
        order = [point_label(p) for p in spec.points()]
        outcome.summary = write_summary(out_dir, rows, f"Campaign {spec.source}", notes,
                                        order)
    return outcome


def _shown(path: Path) -> str:
    """``path`` relative to the working folder when it is inside it, else as it is."""
    try:
        return str(Path(path).relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def _run(todo, results, outcome, workers, scheduler, retries, stream, done_before, total):
    from distributed import as_completed

    client, cluster = _connect(workers, scheduler, retries)
    progress = Progress(total, stream)
    n_failed = sum(1 for r in outcome.rows.values() if failed(r))
    futures = {}
    try:
        run_id = uuid.uuid4().hex[:8]      # fresh keys: nothing of an earlier driver reused
        for case in todo:
            fut = client.submit(run_on_worker, case, key=f"truss-case-{case.case_id}-{run_id}",
                                retries=retries)
            futures[fut.key] = (fut, case)
        pending = as_completed([f for f, _c in futures.values()])
        _collect(client, pending, futures, results, outcome, progress, n_failed)
    finally:
        client.cancel([f for f, _c in futures.values()])
        client.close()
        if cluster is not None:
            cluster.close()


def _collect(client, pending, futures, results, outcome, progress, n_failed) -> None:
    """Write each case's row as its future in ``pending`` (an ``as_completed``) ends.

    A future can be handed out finished and be *lost* before it is read: its result
    lived on a worker that died in between. The scheduler computes it again, so it is
    put back into ``pending`` to be handed out again then; only a future the cluster
    cancelled is counted lost (``outcome.lost``: run the command again)."""
    running, last_poll = 0, 0.0
    while not pending.is_empty():
        for fut in (pending.next_batch(block=False) if pending.has_ready() else []):
            case = futures[fut.key][1]
            status = fut.status
            if status == "finished":
                row = fut.result()
            elif status == "error":
                exc = fut.exception()
                row = _error_row(case, f"{type(exc).__name__}: {exc}")
            elif status == "cancelled":             # the cluster gave it up: not written
                outcome.lost += 1
                continue
            else:                                   # lost with its worker: computed again
                pending.add(fut)
                continue
            if case.case_id in outcome.rows:       # (a case is written once)
                continue
            results.append(row)
            outcome.rows[case.case_id] = row
            outcome.ran += 1
            n_failed += failed(row)
        now = time.monotonic()
        if now - last_poll > 1.0:
            running, last_poll = _running(client, futures), now
        progress.update(len(outcome.rows), n_failed, running)
        time.sleep(0.1)
    progress.update(len(outcome.rows), n_failed, 0, final=True)


def _running(client, futures) -> int:
    """Cases being computed now: our tasks on each worker, at most its thread count."""
    try:
        processing = client.processing()
        threads = client.nthreads()
    except Exception:  # noqa: BLE001 - only the progress line depends on it
        return 0
    return sum(min(sum(1 for k in keys if k in futures), threads.get(w, 1))
               for w, keys in processing.items())
