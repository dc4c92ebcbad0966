"""The campaign report: the Wilson interval, the summary and the report of a made-up table."""

import json
import math
import re

import numpy as np
import pandas as pd
import pytest
from scipy.stats import norm

from mmvs_drake.campaigns import table
from mmvs_drake.campaigns.report import (
    bin_edges,
    summary_rows,
    wilson_interval,
    worst_runs,
    write_report,
)


@pytest.mark.parametrize(
    "k, n, low, high",
    [
        # Newcombe (1998), Statistics in Medicine 17:857, Table I, method 3 (Wilson score).
        (81, 263, 0.2553, 0.3662),
        (15, 148, 0.0624, 0.1605),
        (0, 20, 0.0, 0.1611),
        (1, 29, 0.0061, 0.1718),
    ],
)
def test_wilson_interval_matches_the_published_values(k, n, low, high):
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(low, abs=5e-5)
    assert hi == pytest.approx(high, abs=5e-5)


def _wilson(k: int, n: int, z: float) -> tuple[float, float]:
    """Wilson's interval in closed form: (p̂ + z²/2n ∓ z √(p̂(1−p̂)/n + z²/4n²)) / (1 + z²/n)."""
    p = k / n
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return tuple((p + z * z / (2 * n) + sign * half) / (1 + z * z / n) for sign in (-1, 1))


def test_wilson_interval_is_the_closed_form():
    z = norm.ppf(0.975)  # a two-sided 95 % interval
    for k, n in [(0, 1), (0, 10), (3, 10), (10, 10), (198, 200), (0, 200), (200, 200)]:
        lo, hi = wilson_interval(k, n)
        expected = _wilson(k, n, z)
        assert lo == pytest.approx(expected[0], rel=1e-12, abs=1e-15), (k, n)
        assert hi == pytest.approx(expected[1], rel=1e-12), (k, n)
    # At the ends: k = 0 gives [0, z²/(n + z²)], k = n gives [n/(n + z²), 1].
    assert wilson_interval(0, 10) == pytest.approx((0.0, z * z / (10 + z * z)), rel=1e-12)
    assert wilson_interval(10, 10) == pytest.approx((10 / (10 + z * z), 1.0), rel=1e-12)
    z99 = norm.ppf(0.995)
    assert wilson_interval(3, 10, confidence=0.99) == pytest.approx(_wilson(3, 10, z99), rel=1e-12)
    assert all(math.isnan(x) for x in wilson_interval(0, 0))
    with pytest.raises(ValueError, match="0 <= successes <= n"):
        wilson_interval(3, 2)


def _table_rows(text: str) -> list[list[str]]:
    """The cells of every Markdown table row of ``text``; each table's rows have its header's
    number of cells (a ``\\|`` inside a cell does not separate)."""
    rows, width = [], None
    for line in text.splitlines():
        if not line.startswith("|"):
            width = None
            continue
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
        width = width or len(cells)
        assert len(cells) == width, line
        rows.append(cells)
    return rows


def _made_up_rows(rng, controller, n, failures):
    rows = []
    for i in range(n):
        failed = i in failures
        rows.append(
            {
                "controller": controller,
                "index": i,
                "seed": 100 + i,
                "vary:target.speed_mps": float(rng.uniform(0.05, 0.4)),
                "completed": i != 3,
                "passed": not failed and i != 3,
                "error": "ValueError: boom" if i == 3 else None,
                "judged_final_error_px": None if i == 3 else float(10.0 if failed else i / n),
                "final_max_abs_feature_error_px": None if i == 3 else float(i / n),
                "min_obstacle_clearance_m": float(0.3 + 0.01 * i),
                "rms_velocity_tracking_error": float(0.01 * (i + 1)),
                "bound_px": 4.0,
                "wall_time_s": 2.0,
                "replay_command": f"mmvs run experiment2 --seed {100 + i}",
            }
        )
    return rows


def test_bins_of_values_equal_to_within_rounding_are_finite():
    # A campaign of two 0.5 s runs: the chatter of both is 1e-14 m/s, to within rounding,
    # which numpy cannot split into 30 bins.
    with pytest.raises(ValueError, match="Too many bins"):
        np.histogram_bin_edges(np.array([1.0e-14, 1.0e-14 + 1e-29]), bins=30)
    edges = bin_edges(np.array([1.0e-14, 1.0e-14 + 1e-29]))
    assert len(edges) == 31 and edges[0] < 1.0e-14 < edges[-1] and np.all(np.diff(edges) > 0)
    np.testing.assert_allclose(bin_edges(np.zeros(3))[[0, -1]], [-0.5, 0.5])
    np.testing.assert_allclose(bin_edges(np.array([0.0, 3.0])), np.linspace(0.0, 3.0, 31))
    assert bin_edges(np.array([])) == 10


def test_report_of_a_made_up_table(tmp_path):
    rng = np.random.default_rng(3)
    rows = _made_up_rows(rng, "paper+adaptive", 20, {7}) + _made_up_rows(
        rng, "ibvs+none", 20, {1, 2}
    )
    table.write_part(rows[:13], tmp_path)
    table.write_part(rows[13:], tmp_path)
    (tmp_path / "campaign.json").write_text(json.dumps({"scenario": "experiment2", "runs": 20}))
    # Two calls of mmvs sweep, each on 2 threads.
    calls = [{"wall_time_s": t, "ran": n, "threads": 2} for t, n in ((30.0, 13), (60.0, 27))]
    (tmp_path / "history.jsonl").write_text("".join(json.dumps(c) + "\n" for c in calls))
    frame = table.read_table(tmp_path)
    assert len(frame) == 40 and list(frame["controller"][:2]) == ["ibvs+none"] * 2
    summary = {r["controller"]: r for r in summary_rows(frame)}
    # Run 3 raised (not passed), run 7 failed: 18 of 20; IBVS: 17 of 20.
    assert summary["paper+adaptive"]["passed"] == 18 and summary["ibvs+none"]["passed"] == 17
    assert summary["paper+adaptive"]["completed"] == 19
    lo, hi = wilson_interval(18, 20)
    assert summary["paper+adaptive"]["wilson_low"] == lo
    errors = [i / 20 for i in range(20) if i not in (3, 7)] + [10.0]
    assert summary["paper+adaptive"]["median judged_final_error_px"] == np.median(errors)
    worst = worst_runs(frame, 2)
    assert list(worst[worst["controller"] == "paper+adaptive"]["index"]) == [3, 7]
    path = write_report(tmp_path)
    text = path.read_text()
    assert "cases that every controller ran" not in text  # both ran all 20
    rows = _table_rows(text)
    assert ["paper+adaptive", "20", "19", "18", "90.0 %"] in [r[:5] for r in rows]
    assert f"[{100 * lo:.1f} %, {100 * hi:.1f} %]" in text
    assert "`mmvs run experiment2 --seed 103 --out results/replay_paper_adaptive_3`" in text
    assert "1 run raised." not in text and "2 runs raised." in text
    assert (
        "- wall time 1.5 min for 40 runs in 2 calls on 2 worker threads: 1600 runs per hour"
        in text
    )
    # One controller with fewer cases: the side-by-side summary on the shared ones.
    table.write_part(_made_up_rows(rng, "no_feedforward+none", 10, set()), tmp_path)
    (tmp_path / "history.jsonl").write_text('{"wall_time_s": 60.0, "ran": 50, "threads": 1}\n')
    text = write_report(tmp_path).read_text()
    assert "for 50 runs in 1 call on 1 worker thread: 3000 runs per hour" in text
    assert "On the 10 cases that every controller ran:" in text
    k = sum(1 for i in range(10) if i not in (3, 7))
    assert ["paper+adaptive", "10", "9", str(k), f"{10 * k:.1f} %"] in [
        r[:5] for r in _table_rows(text)
    ]
    for name in ("fig_success", "fig_histograms", "fig_cdfs", "fig_scatter"):
        assert (tmp_path / f"{name}.png").stat().st_size > 10_000
        assert f"![{name}]({name}.png)" in text


def test_table_keeps_the_latest_row_of_a_run_and_consolidates(tmp_path):
    table.write_part([{"controller": "a", "index": 0, "x": 1.0}], tmp_path)
    table.write_part(
        [{"controller": "a", "index": 0, "x": 2.0}, {"controller": "a", "index": 1, "x": None}],
        tmp_path,
    )
    assert table.done_run_ids(tmp_path) == {("a", 0), ("a", 1)}
    assert list(table.read_table(tmp_path)["x"].fillna(-1)) == [2.0, -1]
    table.consolidate(tmp_path)
    assert not list((tmp_path / "parts").glob("*.parquet"))
    frame = pd.read_parquet(tmp_path / "runs.parquet")
    assert list(frame["index"]) == [0, 1] and frame["x"][0] == 2.0


def test_report_of_an_empty_folder_is_refused(tmp_path):
    with pytest.raises(ValueError, match="no campaign table"):
        write_report(tmp_path)
