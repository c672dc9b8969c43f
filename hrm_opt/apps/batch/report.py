"""Reports of a batch: per-group summaries of stored runs, as a table, CSV or bars.

``hrm-opt report results.sqlite --group-by method,problem`` shows, per group of the
runs stored by :func:`hrm_opt.apps.batch.run.run_batch`, the runs, success rate,
medians and 95th percentiles of path length, clearance and solve time
(:func:`summarize_rows`), as a fixed-width table (:func:`format_summary`), CSV
(:func:`write_csv`) or bars (:func:`plot_summary`; matplotlib is imported only there).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hrm_opt._files import atomic_write_text
from hrm_opt.exceptions import BadInputError

__all__ = [
    "GroupSummary",
    "summarize_rows",
    "format_summary",
    "write_csv",
    "plot_summary",
    "GROUP_KEYS",
]

#: Columns ``hrm-opt report --group-by`` accepts.
GROUP_KEYS = ("method", "problem", "options", "seed", "host", "status")


@dataclass(frozen=True)
class GroupSummary:
    """One row of a batch report.

    Attributes
    ----------
    key : tuple of str
        Values of the group-by columns.
    runs, successes, errors : int
        Runs, certified successes and runs of status ``error`` in the group.
    success_rate : float
        successes / runs.
    path_length_m, path_length_p95_m : float
        Median and 95th percentile of the path length over the successes [m].
    min_clearance_m, min_clearance_p95_m : float
        Median and 95th percentile of the certified clearance over the successes [m].
    solve_time_s, solve_time_p95_s : float
        Median and 95th percentile of the solve time over the runs that did not end in
        ``error`` (a crashed or timed-out run has no solve time) [s].
    outcomes : dict
        Runs per status (``{"success": 40, "collision": 6, "failed": 4}``), the most
        frequent first.
    """

    key: tuple
    runs: int
    successes: int
    errors: int
    success_rate: float
    path_length_m: float
    path_length_p95_m: float
    min_clearance_m: float
    min_clearance_p95_m: float
    solve_time_s: float
    solve_time_p95_s: float
    outcomes: dict = field(default_factory=dict)


def _stats(values) -> tuple[float, float]:
    v = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    if not v:
        return math.nan, math.nan
    return float(np.median(v)), float(np.percentile(v, 95))


def _options_label(options_json: str) -> str:
    opts = json.loads(options_json or "{}")
    return " ".join(f"{k}={v}" for k, v in sorted(opts.items())) or "-"


def _group_value(row: dict, key: str) -> str:
    if key == "options":
        return _options_label(row["options_json"])
    return str(row[key])


def summarize_rows(rows: Iterable[dict], group_by: Sequence[str] = ("method",)) -> list:
    """One :class:`GroupSummary` per group of stored runs, in order of first appearance.

    Parameters
    ----------
    rows : iterable of dict
        :meth:`~hrm_opt.apps.batch.store.ResultStore.rows`.
    group_by : sequence of str
        Columns of :data:`GROUP_KEYS`.
    """
    bad = [k for k in group_by if k not in GROUP_KEYS]
    if bad or not group_by:
        raise BadInputError(
            f"cannot group by {bad[0] if bad else 'nothing'!r}; valid: {', '.join(GROUP_KEYS)}",
            field="--group-by",
        )
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault(tuple(_group_value(row, k) for k in group_by), []).append(row)
    out = []
    for key, rs in groups.items():
        ok = [r for r in rs if r["status"] == "success"]
        errors = sum(r["status"] == "error" for r in rs)
        length = _stats(r["path_length_m"] for r in ok)
        clear = _stats(r["min_clearance_m"] for r in ok)
        times = _stats(r["solve_time_s"] for r in rs if r["status"] != "error")
        out.append(
            GroupSummary(
                key,
                len(rs),
                len(ok),
                errors,
                len(ok) / len(rs),
                *length,
                *clear,
                *times,
                _outcomes(rs),
            )
        )
    return out


def _outcomes(rows) -> dict:
    counts: dict[str, int] = {}
    for r in rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    return dict(sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])))


def _fmt(x: float, scale: float, digits: int) -> str:
    return "-" if not math.isfinite(x) else f"{x * scale:.{digits}f}"


def format_summary(rows: Sequence[GroupSummary], group_by: Sequence[str]) -> str:
    """A fixed-width table of :func:`summarize_rows` (lengths in mm, times in ms)."""
    head = [*group_by, "runs", "success", "errors", "length mm", "p95", "clear mm", "p95",
            "time ms", "p95", "outcomes"]  # fmt: skip
    body = [
        [
            *r.key,
            str(r.runs),
            f"{100 * r.success_rate:.1f}%",
            str(r.errors),
            _fmt(r.path_length_m, 1e3, 1),
            _fmt(r.path_length_p95_m, 1e3, 1),
            _fmt(r.min_clearance_m, 1e3, 2),
            _fmt(r.min_clearance_p95_m, 1e3, 2),
            _fmt(r.solve_time_s, 1e3, 1),
            _fmt(r.solve_time_p95_s, 1e3, 1),
            ", ".join(f"{k} {v}" for k, v in r.outcomes.items()),
        ]
        for r in rows
    ]
    n = len(group_by)
    widths = [max(len(c[i]) for c in [head, *body]) for i in range(len(head))]

    def line(cells):
        last = len(cells) - 1  # the outcomes, left-aligned as the group columns
        return "  ".join(
            c.ljust(w) if i < n or i == last else c.rjust(w)
            for i, (c, w) in enumerate(zip(cells, widths, strict=True))
        ).rstrip()

    text = [line(head), "-" * len(line(head))] + [line(c) for c in body]
    return "\n".join(text)


_CSV_COLUMNS = (
    "runs",
    "successes",
    "errors",
    "success_rate",
    "path_length_m",
    "path_length_p95_m",
    "min_clearance_m",
    "min_clearance_p95_m",
    "solve_time_s",
    "solve_time_p95_s",
    "outcomes",
)


def write_csv(path: str | Path, rows: Sequence[GroupSummary], group_by: Sequence[str]) -> None:
    """Write :func:`summarize_rows` as CSV: the group columns, then SI-unit figures
    (medians as ``path_length_m`` etc., 95th percentiles as ``*_p95_*``; NaN empty).
    Written atomically (a temporary file renamed into place)."""
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow([*group_by, *_CSV_COLUMNS])
    for r in rows:
        vals = [getattr(r, c) for c in _CSV_COLUMNS]
        vals[-1] = json.dumps(vals[-1])
        vals = ["" if isinstance(v, float) and not math.isfinite(v) else v for v in vals]
        w.writerow([*r.key, *vals])
    atomic_write_text(path, buf.getvalue())


def plot_summary(path: str | Path, rows: Sequence[GroupSummary], group_by: Sequence[str]) -> None:
    """Bars per group: success rate [%], median path length [mm] and median solve time [s],
    the latter two with a whisker up to the 95th percentile, in the methods' colours when
    grouped by method (matplotlib, Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hrm_opt.apps.style import method_color

    labels = ["\n".join(r.key) for r in rows]
    x = np.arange(len(rows))
    # grouped by method: each bar in its method's colour (the viewer's and the figures')
    k = list(group_by).index("method") if "method" in group_by else None
    colors = [method_color(r.key[k]) if k is not None else "tab:blue" for r in rows]
    fig, axes = plt.subplots(1, 3, figsize=(max(9.0, 1.0 + 1.1 * len(rows) * 3), 4.2))
    panels = [
        ("success rate [%]", [100 * r.success_rate for r in rows], None),
        (
            "path length [mm] (successes)",
            [1e3 * r.path_length_m for r in rows],
            [1e3 * r.path_length_p95_m for r in rows],
        ),
        ("solve time [s]", [r.solve_time_s for r in rows], [r.solve_time_p95_s for r in rows]),
    ]
    for ax, (title, med, p95) in zip(axes, panels, strict=True):
        med = np.nan_to_num(np.asarray(med, float))
        yerr = None
        if p95 is not None:
            up = np.nan_to_num(np.asarray(p95, float)) - med
            yerr = [np.zeros_like(up), np.clip(up, 0, None)]
        ax.bar(x, med, yerr=yerr, capsize=3, color=colors)
        ax.set_title(title, fontsize=10)
        ax.set_xticks(x, labels, rotation=30, ha="right", fontsize=8)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(f"grouped by {', '.join(group_by)}; whiskers to the 95th percentile", fontsize=9)
    fig.tight_layout()
    from hrm_opt.apps.plots import save_figure

    try:
        save_figure(fig, path, dpi=110)
    finally:
        plt.close(fig)
