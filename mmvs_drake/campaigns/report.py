"""``mmvs report DIR``: a campaign's table as ``report.md`` and PNG figures.

- the success rate of each controller under the pass rule, with its 95 % Wilson
  score interval (:func:`wilson_interval`);
- the percentiles of the final error (the pass rule's: max |ξ̃| of the true features
  over the last 2 s), the minimum obstacle clearance, the platform's RMS ṽ and the chatter
  of v_ref[u];
- their histograms and empirical CDFs (``fig_histograms.png``, ``fig_cdfs.png``);
- each metric against each varied key (``fig_scatter.png``; a failed run is a cross);
- the worst runs of each controller, with the ``mmvs run`` command that replays each
  alone (and, with ``replay_check``, the replayed metric next to the row's).
"""

from __future__ import annotations

import gc
import json
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import binomtest

from mmvs_drake.campaigns import table
from mmvs_drake.campaigns.runner import HISTORY_FILE, SPEC_FILE, VARY_PREFIX
from mmvs_drake.experiments.markdown import cell, markdown_table

#: The metrics the report summarises: column → (title, unit).
METRICS = {
    "judged_final_error_px": ("final error", "px"),
    "min_obstacle_clearance_m": ("min clearance", "m"),
    "rms_velocity_tracking_error": ("RMS ṽ (platform)", "m/s, rad/s"),
    "chatter_v_ref_u": ("chatter of v_ref[u]", "m/s"),
}
PERCENTILES = (5, 25, 50, 75, 95)
WORST_RUNS = 5


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion ``successes / n``, by scipy's
    ``binomtest(...).proportion_ci(method="wilson")``; (nan, nan) for n = 0."""
    if n < 0 or not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n, got {successes} of {n}")
    if n == 0:
        return float("nan"), float("nan")
    ci = binomtest(successes, n).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def varied_keys(frame: pd.DataFrame) -> list[str]:
    """The varied keys of a campaign's table (its ``vary:`` columns, without the prefix)."""
    return [c[len(VARY_PREFIX) :] for c in frame.columns if c.startswith(VARY_PREFIX)]


def _values(frame: pd.DataFrame, column: str) -> np.ndarray:
    if column not in frame.columns:
        return np.array([])
    values = pd.to_numeric(frame[column], errors="coerce").to_numpy(dtype=float)
    return values[np.isfinite(values)]


def summary_rows(frame: pd.DataFrame) -> list[dict]:
    """One row per controller: runs, completed, passed, success rate and its interval, the
    medians of :data:`METRICS`."""
    rows = []
    for controller, group in frame.groupby("controller", sort=False):
        n, k = len(group), int(group["passed"].fillna(False).astype(bool).sum())
        completed = int(group["completed"].fillna(False).astype(bool).sum())
        lo, hi = wilson_interval(k, n)
        row = {"controller": controller, "runs": n, "completed": completed, "passed": k}
        row.update(success=k / n, wilson_low=lo, wilson_high=hi)
        for column in METRICS:
            values = _values(group, column)
            row[f"median {column}"] = float(np.median(values)) if values.size else None
        rows.append(row)
    return rows


def common_cases(frame: pd.DataFrame) -> pd.DataFrame:
    """The rows of the cases (indices) that every controller of the table ran."""
    indices = [set(group["index"]) for _, group in frame.groupby("controller", sort=False)]
    shared = set.intersection(*indices) if indices else set()
    return frame[frame["index"].isin(shared)]


def _md_table(header: list[str], rows: list[list]) -> list[str]:
    return markdown_table(header, rows).splitlines()


def _summary_md(frame: pd.DataFrame) -> list[str]:
    header = ["controller", "runs", "completed", "passed", "success", "95 % Wilson interval"]
    header += [f"median {title} ({unit})" for title, unit in METRICS.values()]
    rows = []
    for r in summary_rows(frame):
        cells = [r["controller"], r["runs"], r["completed"], r["passed"]]
        cells += [f"{100 * r['success']:.1f} %"]
        cells += [f"[{100 * r['wilson_low']:.1f} %, {100 * r['wilson_high']:.1f} %]"]
        cells += [r[f"median {c}"] for c in METRICS]
        rows.append(cells)
    return _md_table(header, rows)


def _percentiles_md(frame: pd.DataFrame) -> list[str]:
    header = ["metric", "controller", *(f"p{q}" for q in PERCENTILES), "max", "n"]
    rows = []
    for column, (title, unit) in METRICS.items():
        for controller, group in frame.groupby("controller", sort=False):
            values = _values(group, column)
            if not values.size:
                rows.append([f"{title} ({unit})", controller, *["—"] * (len(PERCENTILES) + 1), 0])
                continue
            cells = [float(v) for v in np.percentile(values, PERCENTILES)]
            rows.append(
                [f"{title} ({unit})", controller, *cells, float(values.max()), values.size]
            )
    return _md_table(header, rows)


def worst_runs(frame: pd.DataFrame, count: int = WORST_RUNS) -> pd.DataFrame:
    """The ``count`` worst runs of each controller: failed first, then the largest final
    error (a run without one, e.g. it raised, counts as the worst)."""
    error = pd.to_numeric(frame.get("judged_final_error_px"), errors="coerce").fillna(np.inf)
    ranked = frame.assign(_failed=~frame["passed"].fillna(False).astype(bool), _error=error)
    ranked = ranked.sort_values(
        ["controller", "_failed", "_error"], ascending=[True, False, False]
    )
    worst = ranked.groupby("controller", sort=False).head(count)
    return worst.drop(columns=["_failed", "_error"])


def replay_metrics(command: str) -> dict:
    """The metrics of a row's run replayed alone in this process (no files written)."""
    from mmvs_drake.experiments.run import parse_run_command, run_scenario

    scenario = parse_run_command(command).load()
    metrics = run_scenario(scenario, None, figures=False, replay=False).metrics
    gc.collect()  # free the run's Drake objects in this thread (see runner.execute_run)
    return metrics


def _colors(controllers: list[str]) -> dict:
    import matplotlib

    cycle = matplotlib.colormaps["tab10"]
    return {c: cycle(i % 10) for i, c in enumerate(controllers)}


def save_success_figure(frame: pd.DataFrame, path: Path) -> Path:
    """Bars of the success rate per controller with their 95 % Wilson intervals."""
    import matplotlib.pyplot as plt

    rows = summary_rows(frame)
    fig, ax = plt.subplots(figsize=(max(4.0, 1.6 + 1.3 * len(rows)), 3.6), layout="constrained")
    x = np.arange(len(rows))
    rate = np.array([100 * r["success"] for r in rows])
    low = np.maximum(0.0, rate - np.array([100 * r["wilson_low"] for r in rows]))
    high = np.maximum(0.0, np.array([100 * r["wilson_high"] for r in rows]) - rate)
    ax.bar(
        x, rate, color=[_colors([r["controller"] for r in rows])[r["controller"]] for r in rows]
    )
    ax.errorbar(x, rate, yerr=[low, high], fmt="none", ecolor="k", capsize=4)
    for xi, r in zip(x, rows, strict=True):
        ax.text(xi, 2, f"{r['passed']}/{r['runs']}", ha="center", va="bottom", fontsize=8)
    ax.set_xticks(x, [r["controller"] for r in rows], rotation=20, ha="right", fontsize=8)
    ax.set_ylabel("success under the pass rule (%)")
    ax.set_ylim(0, 105)
    ax.set_title("success rate, 95 % Wilson interval", fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def bin_edges(values: np.ndarray, n: int = 30) -> np.ndarray | int:
    """n equal bins over ``values``' range (10, numpy's default, when there is none); a range
    too narrow for n finite bins (every run equal to within rounding, e.g. a chatter of
    1e-14 m/s) is widened to ±0.5 % of the value, or ±0.5 about 0."""
    if not values.size:
        return 10
    lo, hi = float(np.min(values)), float(np.max(values))
    if hi - lo <= 1e-9 * max(abs(lo), abs(hi)):
        half = 0.005 * max(abs(lo), abs(hi)) or 0.5
        lo, hi = lo - half, hi + half
    return np.linspace(lo, hi, n + 1)


def save_distribution_figures(frame: pd.DataFrame, out_dir: Path) -> list[Path]:
    """Histograms and empirical CDFs of :data:`METRICS`, one curve per controller."""
    import matplotlib.pyplot as plt

    controllers = list(dict.fromkeys(frame["controller"]))
    colors = _colors(controllers)
    paths = []
    for kind in ("histograms", "cdfs"):
        fig, axes = plt.subplots(
            1, len(METRICS), figsize=(4.2 * len(METRICS), 3.4), layout="constrained"
        )
        for ax, (column, (title, unit)) in zip(axes, METRICS.items(), strict=True):
            everything = _values(frame, column)
            bins = bin_edges(everything)
            for controller in controllers:
                values = np.sort(_values(frame[frame["controller"] == controller], column))
                if not values.size:
                    continue
                if kind == "histograms":
                    ax.hist(
                        values,
                        bins=bins,
                        histtype="step",
                        color=colors[controller],
                        label=controller,
                        linewidth=1.4,
                    )
                    ax.set_ylabel("runs")
                else:
                    y = np.arange(1, values.size + 1) / values.size
                    ax.step(values, y, where="post", color=colors[controller], label=controller)
                    ax.set_ylabel("fraction of runs ≤ x")
            ax.set_xlabel(f"{title} ({unit})")
        axes[0].legend(fontsize=7)
        fig.suptitle("histograms" if kind == "histograms" else "empirical CDFs", fontsize=10)
        path = out_dir / f"fig_{kind}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def save_scatter_figure(frame: pd.DataFrame, path: Path) -> Path | None:
    """Each metric (rows) against each varied key (columns), or with one varied key the
    metrics side by side (one row, wide enough for the title); a failed run is a cross."""
    import matplotlib.pyplot as plt

    keys = varied_keys(frame)
    if not keys:
        return None
    controllers = list(dict.fromkeys(frame["controller"]))
    colors = _colors(controllers)
    one_key = len(keys) == 1
    shape = (1, len(METRICS)) if one_key else (len(METRICS), len(keys))
    fig, axes = plt.subplots(
        *shape,
        squeeze=False,
        layout="constrained",
        figsize=(3.6 * len(METRICS), 3.2) if one_key else (3.2 * len(keys), 2.6 * len(METRICS)),
    )
    passed = frame["passed"].fillna(False).astype(bool)
    for i, (column, (title, unit)) in enumerate(METRICS.items()):
        for j, key in enumerate(keys):
            ax = axes[0, i] if one_key else axes[i, j]
            x = pd.to_numeric(frame[f"{VARY_PREFIX}{key}"], errors="coerce")
            y = pd.to_numeric(frame.get(column, np.nan), errors="coerce")
            y = y if isinstance(y, pd.Series) else pd.Series(np.nan, index=frame.index)
            for controller in controllers:
                mine = frame["controller"] == controller
                for ok, marker in ((True, "o"), (False, "x")):
                    sel = mine & (passed == ok)
                    ax.scatter(
                        x[sel],
                        y[sel],
                        s=10 if ok else 28,
                        marker=marker,
                        alpha=0.6,
                        color=colors[controller],
                        label=controller if ok else None,
                    )
            if one_key or i == len(METRICS) - 1:
                ax.set_xlabel(key)
            if one_key or j == 0:
                ax.set_ylabel(f"{title} ({unit})")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("each metric against each varied key (x: failed the pass rule)", fontsize=10)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _count(n: int, noun: str) -> str:
    """``1 run``, ``2 runs``."""
    return f"{n} {noun}{'s' * (n != 1)}"


def _spec_md(out: Path, frame: pd.DataFrame) -> list[str]:
    spec = json.loads((out / SPEC_FILE).read_text()) if (out / SPEC_FILE).is_file() else {}
    done = frame["index"].nunique()
    lines = [f"# Campaign: {spec.get('scenario', '?')}, {done} of {spec.get('runs', '?')} cases"]
    lines.append("")
    options = [
        f"--{k.replace('_s', '')} {spec[k]}"
        for k in ("robot", "plant", "camera", "duration_s")
        if spec.get(k) is not None
    ]
    lines.append(
        f"- seed {spec.get('seed')}; {' '.join(options) or 'the scenario as it is'}; "
        f"--set {spec.get('sets') or 'none'}"
    )
    lines += [f"- varied: `{text}`" for text in spec.get("vary", [])]
    lines.append(f"- controllers: {', '.join(dict.fromkeys(frame['controller']))}")
    lines.append(
        "- pass rule: the fault catalogue's (mmvs_drake/experiments/faults.py), on the true "
        f"final error, bound {spec.get('bound_px') or 'the catalogue’s 4'} px whatever the "
        "noise (mmvs_drake/campaigns/runner.py)"
    )
    history = out / HISTORY_FILE
    if history.is_file():
        calls = [json.loads(line) for line in history.read_text().splitlines() if line.strip()]
        wall = sum(c["wall_time_s"] for c in calls)
        ran = sum(c["ran"] for c in calls)
        workers = sorted({c["threads"] for c in calls if c.get("threads")})
        threads = " and ".join(map(str, workers)) or "?"
        lines.append(
            f"- wall time {wall / 60:.1f} min for {_count(ran, 'run')} in "
            f"{_count(len(calls), 'call')} on {threads} worker thread"
            f"{'s' * (workers != [1])}: {3600 * ran / max(wall, 1e-9):.0f} runs per hour; "
            f"the runs' own wall times sum to {frame['wall_time_s'].sum() / 60:.1f} min"
        )
    return lines


def _worst_md(frame: pd.DataFrame, replay_check: int) -> list[str]:
    lines = ["## Worst runs", ""]
    keys = varied_keys(frame)
    for controller, group in worst_runs(frame).groupby("controller", sort=False):
        lines += [f"### {controller}", ""]
        header = ["index", "seed", *keys, "final error (px)", "bound (px)", "passed", "error"]
        rows = [
            [
                r["index"],
                r["seed"],
                *(r[f"{VARY_PREFIX}{k}"] for k in keys),
                r.get("judged_final_error_px"),
                r.get("bound_px"),
                bool(r["passed"]),
                r.get("error"),
            ]
            for _, r in group.iterrows()
        ]
        lines += [*_md_table(header, rows), ""]
        for n, (_, r) in enumerate(group.iterrows()):
            out = f"results/replay_{controller.replace('+', '_')}_{r['index']}"
            lines += [f"- run {r['index']}: `{r['replay_command']} --out {out}`"]
            if n < replay_check and r.get("completed"):
                again = replay_metrics(r["replay_command"])["final_max_abs_feature_error_px"]
                row = r.get("final_max_abs_feature_error_px")
                same = again == row or (again is None and row is None)
                lines += [
                    f"  - replayed: final max |ξ̃| {cell(again, 6)} px, the row's "
                    f"{cell(row, 6)} px: {'identical' if same else 'DIFFERENT'}"
                ]
        lines.append("")
    return lines


def write_report(out_dir: str | Path, replay_check: int = 0) -> Path:
    """``report.md`` and the figures in ``out_dir`` from its table; ``replay_check``: replay
    that many of each controller's worst runs and set the metric beside the row's."""
    out = Path(out_dir)
    frame = table.read_table(out)
    if frame.empty:
        raise ValueError(f"{out}: no campaign table ({table.TABLE_FILE}) with rows")
    figures = [save_success_figure(frame, out / "fig_success.png")]
    figures += save_distribution_figures(frame, out)
    scatter = save_scatter_figure(frame, out / "fig_scatter.png")
    figures += [scatter] if scatter else []
    lines = [*_spec_md(out, frame), "", "## Success under the pass rule", ""]
    lines += [*_summary_md(frame), ""]
    common = common_cases(frame)
    if len(common) < len(frame):
        n = common["index"].nunique()
        lines += [f"On the {n} cases that every controller ran:", "", *_summary_md(common), ""]
    lines += ["## Percentiles", "", *_percentiles_md(frame), ""]
    lines += ["## Figures", ""] + [f"![{p.stem}]({p.name})" for p in figures] + [""]
    lines += _worst_md(frame, replay_check)
    errors = frame[frame["error"].notna()] if "error" in frame.columns else frame.iloc[:0]
    lines += ["## Errors", "", f"{_count(len(errors), 'run')} raised."]
    lines += [
        f"- {r['controller']} run {r['index']}: {r['error']}"
        for _, r in errors.head(10).iterrows()
    ]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
