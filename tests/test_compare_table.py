"""The controller-ablation table (mmvs_drake.experiments.compare) is valid Markdown."""

import re

from mmvs_drake.experiments import compare
from mmvs_drake.experiments.compare import COLUMNS, MODES, comparison_table
from mmvs_drake.scenarios.scenario import load_scenario

#: A ``|`` that separates cells: not escaped as ``\|``.
SEPARATOR = re.compile(r"(?<!\\)\|")

METRICS = {
    "adaptive": {"rms_velocity_tracking_error": 0.05, "final_max_abs_feature_error_px": 1.5},
    "fixed": {"rms_velocity_tracking_error": 0.08, "realtime_factor": 12.0},
    "none": {"rms_velocity_tracking_error": 0.1, "min_obstacle_clearance_m": 0.4},
}


def _table_rows(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith("|")]


def _check_markdown_table(text: str) -> list[list[str]]:
    """Every row has the header's number of unescaped separators; returns the cells."""
    rows = _table_rows(text)
    assert len(rows) >= 3, text
    num_separators = len(SEPARATOR.findall(rows[0]))
    for row in rows:
        assert len(SEPARATOR.findall(row)) == num_separators, row
    assert re.fullmatch(r"\|(:?-{3,}:?\|)+", rows[1]), rows[1]
    return [[cell.strip() for cell in SEPARATOR.split(row)[1:-1]] for row in rows]


def test_comparison_table_is_a_valid_markdown_table():
    cells = _check_markdown_table(comparison_table(METRICS))
    header = cells[0]
    assert len(header) == len(COLUMNS) + 2
    assert r"final max \|ξ̃\| (px)" in header  # the title's bars are escaped, not separators
    assert [row[0] for row in cells[2:]] == list(METRICS)
    assert cells[2][-1] == "-50.0 %" and cells[4][-1] == "+0.0 %"


def test_the_table_keeps_each_columns_format_and_marks_missing_values():
    cells = _check_markdown_table(comparison_table(METRICS))
    assert cells[2][1:4] == ["0.0500", "1.50", "—"]
    assert cells[3][1] == "0.0800" and cells[3][-2] == "12.0"
    assert cells[4][4] == "0.400"


class FakeResult:
    def __init__(self, metrics):
        self.metrics = metrics


def _fake_run(scenario, out_dir, **kwargs):
    return FakeResult(METRICS[scenario.adaptive.mode])


def test_compare_writes_a_valid_markdown_table(tmp_path, monkeypatch):
    monkeypatch.setattr(compare, "run_scenario", _fake_run)
    rows, _ = compare.compare_controllers(load_scenario("experiment1"), tmp_path)
    assert list(rows) == list(MODES)
    text = (tmp_path / "comparison.md").read_text()
    cells = _check_markdown_table(text)
    assert len(cells) == 2 + len(MODES)


def test_compare_prints_each_runs_result_on_its_line(monkeypatch, capsys):
    monkeypatch.setattr(compare, "run_scenario", _fake_run)
    compare.compare_controllers(load_scenario("experiment1"), progress=True)
    assert capsys.readouterr().out.splitlines() == [
        "controller adaptive: RMS ‖ṽ‖ platform 0.0500, final max |ξ̃| (px) 1.50",
        "controller fixed: RMS ‖ṽ‖ platform 0.0800, final max |ξ̃| (px) —",
        "controller none: RMS ‖ṽ‖ platform 0.1000, final max |ξ̃| (px) —",
    ]
