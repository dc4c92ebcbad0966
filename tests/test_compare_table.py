"""The controller-ablation table (mmvs_drake.experiments.compare) is valid Markdown."""

import re

from mmvs_drake.experiments import compare
from mmvs_drake.experiments.compare import COLUMNS, comparison_table
from mmvs_drake.experiments.run import RunSpec

MODES = ("paper+adaptive", "paper+fixed", "paper+none")

#: A ``|`` that separates cells: not escaped as ``\|``.
SEPARATOR = re.compile(r"(?<!\\)\|")

METRICS = {
    "paper+adaptive": {
        "rms_velocity_tracking_error": 0.05,
        "true_final_max_abs_feature_error_px": 1.2,
        "final_max_abs_feature_error_px": 1.5,
    },
    "paper+fixed": {"rms_velocity_tracking_error": 0.08, "realtime_factor": 12.0},
    "paper+none": {"rms_velocity_tracking_error": 0.1, "min_obstacle_clearance_m": 0.4},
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
    assert r"final max \|ξ̃\| true (px)" in header  # the title's bars are escaped, not separators
    assert [row[0] for row in cells[2:]] == list(METRICS)
    assert cells[2][-1] == "-50.0 %" and cells[4][-1] == "+0.0 %"


def test_the_table_keeps_each_columns_format_and_marks_missing_values():
    cells = _check_markdown_table(comparison_table(METRICS))
    assert cells[2][1:5] == ["0.0500", "1.20", "1.50", "—"]
    assert cells[3][1] == "0.0800" and cells[3][-2] == "12.0"
    assert cells[4][5] == "0.400"


class FakeResult:
    def __init__(self, metrics):
        self.metrics = metrics


def _fake_run(scenario, out_dir, **kwargs):
    return FakeResult(METRICS[scenario.controller.label])


def test_compare_writes_a_valid_markdown_table(tmp_path, monkeypatch):
    monkeypatch.setattr(compare, "run_scenario", _fake_run)
    rows, _ = compare.compare_controllers(RunSpec("experiment1"), tmp_path)
    assert list(rows) == list(MODES)
    text = (tmp_path / "comparison.md").read_text()
    cells = _check_markdown_table(text)
    assert len(cells) == 2 + len(MODES)


def test_compare_prints_each_runs_result_on_its_line(monkeypatch, capsys):
    monkeypatch.setattr(compare, "run_scenario", _fake_run)
    compare.compare_controllers(RunSpec("experiment1"), progress=True)
    assert capsys.readouterr().out.splitlines() == [
        "controller paper+adaptive: RMS ‖ṽ‖ platform 0.0500, final max |ξ̃| true (px) 1.20",
        "controller paper+fixed: RMS ‖ṽ‖ platform 0.0800, final max |ξ̃| true (px) —",
        "controller paper+none: RMS ‖ṽ‖ platform 0.1000, final max |ξ̃| true (px) —",
    ]


def test_compare_runs_the_controllers_it_is_given(monkeypatch):
    monkeypatch.setattr(compare, "run_scenario", _fake_run)
    rows, _ = compare.compare_controllers(
        RunSpec("experiment1"), choices=["paper+none", "paper+adaptive"]
    )
    assert list(rows) == ["paper+none", "paper+adaptive"]
    assert compare.default_choices(RunSpec("experiment1", controller="ibvs")) == [
        "ibvs+adaptive",
        "ibvs+fixed",
        "ibvs+none",
    ]
