"""``summary.md`` of a campaign and its plots (matplotlib, Agg), from ``results.csv`` rows.

Units: Delta V in m/s (sum of |dv|_1 over every committed transfer's burns), makespan and
wall times in s. Delta V and makespan statistics are over the *completed* missions (a
mission that stopped part way has a smaller, meaningless total); completion and
violations are over all missions. A mission is *failed* when it did not complete or its
row has an error (:func:`~truss_assembly.campaign.cases.failed`).
"""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np

from truss_assembly.campaign.cases import failed
from truss_assembly.core.verify import KINDS

PLOTS = ("summary_outcomes.png", "summary_distributions.png")


def _number(text: str) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def _kinds(row: dict) -> Counter:
    out: Counter = Counter()
    for part in filter(None, (row.get("violation_kinds") or "").split(";")):
        kind, _, count = part.partition(":")
        out[kind] += int(count or 0)
    return out


def _stats(values: list[float]) -> tuple[float, float]:
    a = np.array([v for v in values if math.isfinite(v)])
    if not len(a):
        return math.nan, math.nan
    return float(np.median(a)), float(np.percentile(a, 95))


def _fmt(value: float, digits: int = 3) -> str:
    return "-" if not math.isfinite(value) else f"{value:.{digits}g}"


class Group:
    """The rows of one grid point (or of the whole campaign) and their aggregates."""

    def __init__(self, label: str, rows: list[dict]):
        self.label = label
        self.rows = rows
        self.n = len(rows)
        self.completed = [r for r in rows if r.get("completed") == "true"]
        self.failed = [r for r in rows if failed(r)]
        self.errors = [r for r in rows if r.get("error")]
        self.kinds = sum((_kinds(r) for r in rows), Counter())
        self.with_violations = sum(1 for r in rows if _number(r.get("violations")) > 0)
        self.delta_v = _stats([_number(r["delta_v_mps"]) for r in self.completed])
        self.makespan = _stats([_number(r["makespan_s"]) for r in self.completed])
        self.wall = _stats([_number(r["wall_s"]) for r in rows])

    @property
    def completion_rate(self) -> float:
        return len(self.completed) / self.n if self.n else math.nan


def write_summary(out_dir: str | Path, rows: list[dict], title: str, notes: list[str] = (),
                  point_order: list[str] | None = None) -> Path:
    """Write ``out_dir/summary.md`` and its plots for the campaign's ``rows`` (dicts of
    results.csv); ``point_order``: grid-point labels in the spec's order. Returns the
    summary's path."""
    out_dir = Path(out_dir)
    labels = list(point_order or [])
    labels += sorted({r["point"] for r in rows} - set(labels))
    groups = [Group(label, [r for r in rows if r["point"] == label]) for label in labels]
    groups = [g for g in groups if g.n]
    total = Group("all", rows)
    lines = [f"# {title}", ""]
    lines += [f"- {n}" for n in notes]
    lines += ["", "## All missions", "",
              "| missions | completed | completion rate | failed | errors | missions with "
              "violations | violations | Delta V median / p95 (m/s) | makespan median / p95 "
              "(s) | wall per mission median / p95 (s) |",
              "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
              f"| {total.n} | {len(total.completed)} | {_rate(total)} | {len(total.failed)} | "
              f"{len(total.errors)} | {total.with_violations} | {sum(total.kinds.values())} | "
              f"{_pair(total.delta_v, 4)} | {_pair(total.makespan, 5)} | "
              f"{_pair(total.wall, 3)} |",
              "", "## Violations by kind", "",
              "| kind | " + " | ".join(f"#{i + 1}" for i in range(len(groups))) + " | all |",
              "|---|" + "---:|" * (len(groups) + 1)]
    for kind in KINDS:
        lines.append(f"| {kind} | " + " | ".join(str(g.kinds.get(kind, 0)) for g in groups)
                     + f" | {total.kinds.get(kind, 0)} |")
    lines += ["", "## Per grid point", "",
              "| # | grid point | missions | completed | completion rate | violations | "
              "Delta V median / p95 (m/s) | makespan median / p95 (s) |",
              "|---:|---|---:|---:|---:|---:|---:|---:|"]
    for i, g in enumerate(groups):
        lines.append(f"| {i + 1} | {g.label} | {g.n} | {len(g.completed)} | {_rate(g)} | "
                     f"{sum(g.kinds.values())} | {_pair(g.delta_v, 4)} | "
                     f"{_pair(g.makespan, 5)} |")
    lines += ["", "Delta V = sum of |dv|_1 over every committed transfer's burns; Delta V "
              "and makespan over the completed missions.", ""]
    _plots(out_dir, groups)
    lines += [f"![completion and violations per grid point]({PLOTS[0]})", "",
              f"![Delta V and makespan per grid point]({PLOTS[1]})", ""]
    if total.failed:
        lines += ["## Failed missions", "", "| case | seed | grid point | why |",
                  "|---|---:|---|---|"]
        for r in total.failed[:30]:
            why = (r.get("error") or r.get("message") or "").replace("|", "/")[:200]
            lines.append(f"| {r['case_id']} | {r['seed']} | {r['point']} | {why} |")
        if len(total.failed) > 30:
            lines.append(f"\n({len(total.failed) - 30} more in results.csv)")
        lines.append("")
    path = out_dir / "summary.md"
    tmp = path.with_name("summary.md.tmp")
    tmp.write_text("\n".join(lines))
    tmp.replace(path)
    return path


def _rate(g: Group) -> str:
    return "-" if not g.n else f"{100.0 * g.completion_rate:.1f} %"


def _pair(stats: tuple[float, float], digits: int) -> str:
    return f"{_fmt(stats[0], digits)} / {_fmt(stats[1], digits)}"


def _plots(out_dir: Path, groups: list[Group]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [f"#{i + 1}" for i in range(len(groups))]
    x = np.arange(len(groups))
    fig, (ax_rate, ax_kind) = plt.subplots(1, 2, figsize=(11, 4))
    ax_rate.bar(x, [100.0 * g.completion_rate for g in groups], color="tab:green")
    ax_rate.set_ylim(0, 105)
    ax_rate.set_ylabel("missions completed (%)")
    ax_rate.set_title("completion per grid point")
    bottom = np.zeros(len(groups))
    for kind in KINDS:
        counts = np.array([g.kinds.get(kind, 0) for g in groups], float)
        if counts.any():
            ax_kind.bar(x, counts, bottom=bottom, label=kind)
            bottom += counts
    if bottom.any():
        ax_kind.legend(fontsize=8)
    else:
        ax_kind.text(0.5, 0.5, "no violations", ha="center", va="center",
                     transform=ax_kind.transAxes)
    ax_kind.set_ylabel("violations (count)")
    ax_kind.set_title("violations by kind per grid point")
    for ax in (ax_rate, ax_kind):
        ax.set_xticks(x, names)
        ax.set_xlim(-0.5, len(groups) - 0.5)
        ax.set_xlabel("grid point (table in summary.md)")
    fig.tight_layout()
    fig.savefig(out_dir / PLOTS[0], dpi=100)
    plt.close(fig)

    fig, (ax_dv, ax_ms) = plt.subplots(1, 2, figsize=(11, 4))
    for ax, column, label in ((ax_dv, "delta_v_mps", "Delta V, sum |dv|_1 (m/s)"),
                              (ax_ms, "makespan_s", "makespan (s)")):
        data = [[v for v in (_number(r[column]) for r in g.completed) if math.isfinite(v)]
                for g in groups]
        shown = [(i, d) for i, d in enumerate(data) if d]
        if shown:
            ax.boxplot([d for _i, d in shown], positions=[i for i, _d in shown])
        ax.set_xticks(x, names)
        ax.set_xlim(-0.5, len(groups) - 0.5)
        ax.set_ylabel(label)
        ax.set_xlabel("grid point (completed missions)")
    ax_dv.set_title("Delta V per mission")
    ax_ms.set_title("makespan per mission")
    fig.tight_layout()
    fig.savefig(out_dir / PLOTS[1], dpi=100)
    plt.close(fig)
