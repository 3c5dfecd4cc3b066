"""The table, the checks of issue 13 and the figure from benchmarks/exploration.py's rows.

A row is one scored prefix of one session: method, shape, seed, touches, chamfer_pct and chamfer_mm (or
error); explore and until rows carry next_ray_s, the (contacts so far, seconds) of every next_ray call.
"""

from __future__ import annotations

import math
import statistics
from collections import defaultdict
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.ticker import FixedLocator, FuncFormatter, NullLocator

SHOWN = (5, 10, 15, 20, 30, 40)  # the table's columns
METHODS = {  # method: (label, colour)
    "explore": ("explore (GPIS posterior, region only)", "tab:blue"),
    "spread": ("spread (oracle: plans on the true mesh)", "tab:orange"),
    "grid": ("blind grid (region only)", "tab:green"),
}
Y_TICKS = (0.5, 0.7, 1, 1.5, 2, 3, 4, 5, 7, 10, 15, 20, 30)  # the log axes' labels (mm or %)
TIMED_FROM = 80  # next_ray calls with at least this many contacts count as 'at 100 contacts'

Curves = dict[tuple[str, str], dict[int, float]]  # (method, shape) -> touches -> mean over seeds


def _ok(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [r for r in rows if "chamfer_pct" in r]


def curves(rows: list[dict[str, Any]], key: str = "chamfer_pct") -> Curves:
    """The mean over seeds of `key` per (method, shape) and touches."""
    values: dict[tuple[str, str], dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    for r in _ok(rows):
        values[(r["method"], r["shape"])][r["touches"]].append(r[key])
    return {k: {n: statistics.fmean(v) for n, v in sorted(by.items())} for k, by in values.items()}


def seeds_scored(rows: list[dict[str, Any]]) -> dict[tuple[str, str], dict[int, int]]:
    """How many seeds were scored per (method, shape) and touches."""
    count: dict[tuple[str, str], dict[int, int]] = defaultdict(lambda: defaultdict(int))
    for r in _ok(rows):
        count[(r["method"], r["shape"])][r["touches"]] += 1
    return count


def shape_order(rows: list[dict[str, Any]]) -> list[str]:
    seen = dict.fromkeys(r["shape"] for r in rows)
    return list(seen)


def _cell(value: float | None) -> str:
    return "—" if value is None or math.isnan(value) else f"{value:.2f}"


def table(rows: list[dict[str, Any]]) -> str:
    """Chamfer-L1 (% of the longest side, mean over seeds) per shape, method and touches, and the median
    over the shapes."""
    mean = curves(rows)
    seeds = len({r["seed"] for r in rows})
    lines = [
        f"Chamfer-L1 in % of the longest side (0.15 m), mean over {seeds} seed(s); reconstructions with "
        "support plane z = 0 (planar4: extruded 0.08 m).",
        "",
        "| shape | method | " + " | ".join(f"{n} touches" for n in SHOWN) + " |",
        "|---|---|" + "---|" * len(SHOWN),
    ]
    names, count = shape_order(rows), seeds_scored(rows)
    for shape in names:
        for method in METHODS:
            by, k = mean.get((method, shape), {}), count.get((method, shape), {})
            cells = [_cell(by.get(n)) + (f" ({k[n]}/{seeds})" if 0 < k.get(n, 0) < seeds else "") for n in SHOWN]
            lines.append(f"| {shape} | {method} | " + " | ".join(cells) + " |")
    for method in METHODS:
        medians = []
        for n in SHOWN:
            got = [mean[(method, s)][n] for s in names if n in mean.get((method, s), {})]
            medians.append(statistics.median(got) if len(got) == len(names) else None)
        lines.append(f"| **median over shapes** | {method} | " + " | ".join(_cell(v) for v in medians) + " |")
    lines += [
        "",
        "(k/3): only k of the seeds' sessions got that far (an exploration that ends early, with nothing "
        "reachable left to try, has no longer prefixes); the mean is over those.",
    ]
    return "\n".join(lines)


def _ratio_check(mean: Curves, names: list[str]) -> list[str]:
    """(a) explore / spread at 20 touches over the shapes, and on the halfpipe at 13."""
    ratios = {s: mean[("explore", s)][20] / mean[("spread", s)][20] for s in names if _has(mean, s, 20)}
    lines = ["**(a) explore / spread, Chamfer-L1 at the same touches** (target: median <= 1.0)", ""]
    if ratios:
        median = statistics.median(ratios.values())
        each = ", ".join(f"{s} {v:.2f}" for s, v in ratios.items())
        lines.append(f"- at 20 touches: median **{median:.2f}** over {len(ratios)} shapes ({each})")
    if _has(mean, "halfpipe", 13):
        hp = mean[("explore", "halfpipe")][13] / mean[("spread", "halfpipe")][13]
        lines.append(f"- halfpipe at 13 touches: **{hp:.2f}**")
    return lines


def _has(mean: Curves, shape: str, n: int) -> bool:
    return n in mean.get(("explore", shape), {}) and n in mean.get(("spread", shape), {})


def _grid_check(mean: Curves, names: list[str]) -> list[str]:
    """(b) how many touches the blind grid needs to reach explore's error at 20."""
    lines = ["**(b) touches the blind grid needs for explore's error at 20 touches** (target: >= 40)", ""]
    needs = []
    for s in names:
        goal, grid = mean.get(("explore", s), {}).get(20), mean.get(("grid", s), {})
        if goal is None or not grid:
            continue
        reached = [n for n, v in grid.items() if v <= goal]
        needs.append(min(reached) if reached else math.inf)
        said = f"{needs[-1]}" if reached else f"more than {max(grid)}"
        lines.append(f"- {s}: explore at 20: {goal:.2f} %; the grid reaches it at **{said}** touches")
    if needs:
        met = sum(n >= 40 for n in needs)
        median = statistics.median(needs)
        said = f"{median:g}" if math.isfinite(median) else "beyond the grid's last prefix"
        lines.append(f"- {met} of {len(needs)} shapes need >= 40; median {said}")
    return lines


def _until_check(rows: list[dict[str, Any]], mean: Curves, names: list[str]) -> list[str]:
    """(c) where --until stopped, and its error against the 60-ray spread plan's."""
    lines = ["**(c) --until sessions (cap 60 touches)** (targets: stop before 60; error within 2x spread at 60)", ""]
    until = [r for r in _ok(rows) if r["method"] == "until"]
    if not until:
        return []
    std_mm = 1e3 * until[0]["until"]
    lines[0] = lines[0].replace("sessions", f"{std_mm:g} mm sessions")
    for s in names:
        mine = [r for r in until if r["shape"] == s]
        spread = mean.get(("spread", s), {}).get(60)
        if not mine or spread is None:
            continue
        touches = [r["touches"] for r in mine]
        error = statistics.fmean(r["chamfer_pct"] for r in mine)
        by_until = sum(_stop_kind(r.get("end_reason", "")) == "the std fell below --until" for r in mine)
        lines.append(
            f"- {s}: stopped at {', '.join(map(str, touches))} touches ({max(touches)} at most; {by_until} of "
            f"{len(mine)} by the std); error {error:.2f} % against spread at 60: {spread:.2f} % (ratio "
            f"**{error / spread:.2f}**)"
        )
    reasons = defaultdict(int)
    for r in until:
        reasons[_stop_kind(r.get("end_reason", ""))] += 1
    lines.append("- why they stopped: " + "; ".join(f"{k}: {v}" for k, v in sorted(reasons.items())))
    return lines


def _stop_kind(reason: str) -> str:
    """The kind of a planner's end reason ('the surface std 1.88 mm is below 2 mm ...': the std)."""
    if "no place on the predicted surface is left" in reason:
        return "no place on the predicted surface left to touch"
    if "is below" in reason:
        return "the std fell below --until"
    if "touches made" in reason:
        return "the cap of touches"
    return reason


def _timing_check(rows: list[dict[str, Any]]) -> list[str]:
    """(d) the time of the planner's next_ray calls at TIMED_FROM contacts and beyond."""
    sessions = {
        (r["shape"], r["seed"]): r["next_ray_s"] for r in rows if r["method"] == "explore" and "next_ray_s" in r
    }
    calls = [(c, s) for timed in sessions.values() for c, s in timed]
    lines = [
        f"**(d) planning time per chosen ray** (target: at most 0.5 s at 100 contacts; every next_ray call of "
        f"the {len(sessions)} explore sessions)",
        "",
    ]
    for lo, hi in ((0, 19), (20, 39), (40, 59), (60, TIMED_FROM - 1), (TIMED_FROM, 100)):
        took = [s for c, s in calls if lo <= c <= hi]
        if took:
            lines.append(
                f"- {lo}-{hi} contacts so far: median {statistics.median(took):.3f} s, max {max(took):.3f} s "
                f"({len(took)} next_ray calls)"
            )
    return lines


def checks(rows: list[dict[str, Any]]) -> str:
    mean, names = curves(rows), shape_order(rows)
    parts = [_ratio_check(mean, names), _grid_check(mean, names), _until_check(rows, mean, names), _timing_check(rows)]
    failed = [r for r in rows if "error" in r]
    if failed:
        notes = [
            f"- {r['method']} {r['shape']} seed {r['seed']} at {r.get('touches', '?')}: {r['error']}" for r in failed
        ]
        parts.append(["**Failed sessions or prefixes**", "", *notes])
    return "\n\n".join("\n".join(p) for p in parts if p)


def figure(rows: list[dict[str, Any]], path: Path) -> None:
    """One panel per shape (mean over seeds, mm; --until sessions as crosses), and the median over shapes (%)."""
    mm, pct, names = curves(rows, "chamfer_mm"), curves(rows), shape_order(rows)
    cols = 4
    fig, axes = plt.subplots(math.ceil((len(names) + 1) / cols), cols, figsize=(16, 7.5), dpi=110, squeeze=False)
    for ax, shape in zip(axes.flat, names, strict=False):
        for method, (label, colour) in METHODS.items():
            by = mm.get((method, shape), {})
            ax.plot(list(by), list(by.values()), "o-", color=colour, ms=3, label=label)
        until = [r for r in _ok(rows) if r["method"] == "until" and r["shape"] == shape]
        ax.plot([r["touches"] for r in until], [r["chamfer_mm"] for r in until], "x", color="tab:blue", ms=7,
                label="explore --until (each seed)")  # fmt: skip
        ax.set_title(shape, fontsize=10)
        ax.set_ylabel("Chamfer-L1 [mm]")
    median_ax = axes.flat[len(names)]
    for method, (label, colour) in METHODS.items():
        common = sorted(set.intersection(*(set(pct.get((method, s), {})) for s in names)))
        median_ax.plot(common, [statistics.median(pct[(method, s)][n] for s in names) for n in common], "o-",
                       color=colour, ms=3, label=label)  # fmt: skip
    median_ax.set_title("median over shapes", fontsize=10)
    median_ax.set_ylabel("Chamfer-L1 [% of longest side]")
    for ax in axes.flat[: len(names) + 1]:
        ax.set_xlabel("touches")
        ax.set_yscale("log")
        ax.yaxis.set_major_locator(FixedLocator(Y_TICKS))
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.yaxis.set_minor_locator(NullLocator())
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes.flat[len(names) + 1 :]:
        ax.axis("off")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=9, frameon=False)
    fig.suptitle("Reconstruction error against touches (lock-step bench)")
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    fig.savefig(path)
    plt.close(fig)


def report(rows: list[dict[str, Any]], png: Path | None) -> str:
    """The Markdown text: the table and the checks (and the figure into `png`)."""
    if png is not None:
        figure(rows, png)
    return table(rows) + "\n\n" + checks(rows) + "\n"
