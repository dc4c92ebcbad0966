"""The fault catalogue: every case (≤ 20 s simulated) passes the pass rule; the rule itself."""

import argparse
import re

import numpy as np
import pytest

from mmvs_drake.experiments import faults
from mmvs_drake.experiments.faults import (
    FaultCase,
    faults_markdown,
    judge,
    load_catalogue,
    run_case,
)
from mmvs_drake.scenarios.scenario import load_scenario

CATALOGUE = load_catalogue()


def test_the_catalogue_has_each_fault_mild_and_severe_and_the_reported_cases():
    names = {c.name for c in CATALOGUE.cases}
    for fault in ("noise", "latency", "drops", "occlusion", "marker-loss", "payload",
                  "odometry", "laser", "chi-error"):  # fmt: skip
        assert {f"{fault}-mild", f"{fault}-severe"} <= names, fault
    assert sum(c.level == "reported" for c in CATALOGUE.cases) == 5
    for case in CATALOGUE.cases:
        assert case.level == "mild" or case.why, case.name  # a stated bound is justified
    duration = load_scenario(CATALOGUE.scenario, CATALOGUE.base_overrides).duration_s
    assert duration <= 20.0


def _signals(n=100, v=0.1, stopped_from=None, xi_error=1.0):
    t = np.arange(n) * 0.04
    stopped = np.zeros(n)
    if stopped_from is not None:
        stopped[t >= stopped_from] = 1.0
    speed = np.where(stopped > 0, 0.0, v)
    return {
        "t": t,
        "xi_d": np.zeros(3),
        "features": np.full((n, 4), xi_error),
        "xi_valid": 1.0 - stopped,
        "v_ref": np.tile([0.1, 0.1, 0.1, 0.1, 0.1], (n, 1)),
        "v": np.outer(speed, np.ones(5)),
        "obstacle_clearance": np.full(n, 0.3),
        "chi_hat": np.tile([0.2, 0.2, 0.0, 1.0, 0.0, 1.0], (n, 1)),
        "stopped": stopped,
    }


def test_the_pass_rule_on_hand_made_signals():
    scenario = load_scenario("experiment2")
    mild = FaultCase(name="x", level="mild")
    assert judge(_signals(), scenario, mild, 4.0)["passed"]
    assert not judge(_signals(xi_error=5.0), scenario, mild, 4.0)["passed"]
    # Over the velocity limit (0.7 m/s) by more than 5 %: unsafe whatever the error.
    fast = _signals()
    fast["v"][10, 0] = 0.75
    assert not judge(fast, scenario, mild, 4.0)["passed"]
    # A target given up, then the robot still: stopped safely.
    lost = _signals(stopped_from=1.0)
    lost["features"][lost["stopped"] > 0] = np.nan
    row = judge(lost, scenario, mild, 4.0)
    assert row["passed"] and row["stopped_at_s"] == pytest.approx(1.0)
    # Still moving 2 s after giving it up: not safe.
    lost["v"][-1, 1] = 0.02
    assert not judge(lost, scenario, mild, 4.0)["passed"]
    # NaN in v_ref, or χ̂ out of its box.
    bad = _signals()
    bad["v_ref"][3, 2] = np.nan
    assert not judge(bad, scenario, mild, 4.0)["passed"]
    box = _signals()
    box["chi_hat"][-1, 0] = -1.0
    assert not judge(box, scenario, mild, 4.0)["chi_hat_in_box"]
    # A controller with no χ̂ is judged on the rest (its box check does not apply).
    plain = _signals()
    del plain["chi_hat"]
    row = judge(plain, scenario, mild, 4.0)
    assert row["chi_hat_in_box"] is None and row["passed"]


def test_the_table_is_valid_markdown():
    rows = [{"name": "a|b", "level": "mild", "completed": False, "error": "x", "passed": False}]
    table = faults_markdown(rows).splitlines()
    header_bars = table[0].replace("\\|", "").count("|")
    assert all(line.replace("\\|", "").count("|") == header_bars for line in table[:3])
    assert table[-1] == "0 of 1 case passed."
    passed = {
        "name": "noise-mild", "level": "mild", "completed": True, "finite": True,
        "peak_v_ref_ratio": 0.81234, "peak_v_ratio": 0.9, "chatter_v_ref_u_mps": 0.004412,
        "min_clearance_m": None, "chi_hat_in_box": True, "final_error_px": 1.234,
        "stopped_at_s": None, "recovered": None, "bound_px": 4.0, "passed": True,
    }  # fmt: skip
    table = faults_markdown([*rows, passed]).splitlines()
    cells = [c.strip() for c in re.split(r"(?<!\\)\|", table[3])[1:-1]]
    assert cells == ["noise-mild", "mild", "yes", "yes", "0.812", "0.9", "0.00441", "—", "yes",
                     "1.23 px", "4", "yes"]  # fmt: skip
    assert re.split(r"(?<!\\)\|", table[2])[1].strip() == "a\\|b"
    assert table[-1] == "1 of 2 cases passed."


def test_mmvs_faults_counts_one_case_in_the_singular(tmp_path, monkeypatch, capsys):
    row = {"name": "noise-mild", "level": "mild", "completed": True, "passed": True}
    monkeypatch.setattr(faults, "run_catalogue", lambda catalogue, progress: [row])
    args = argparse.Namespace(
        catalogue=None,
        scenario=None,
        robot=None,
        controller=None,
        only=["noise-mild"],
        out=str(tmp_path),
    )
    assert faults.cmd_faults(args) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "mmvs faults experiment2: 1 case" and "1 of 1 case passed." in out


@pytest.mark.slow
@pytest.mark.long
@pytest.mark.parametrize("case", CATALOGUE.cases, ids=lambda c: c.name)
def test_catalogue_case_passes(case):
    """Each case (20 s simulated) passes the pass rule; `make test-all` (CI) runs them."""
    row = run_case(CATALOGUE, case)
    if case.expect_error:
        assert row["refused"], row
    else:
        assert row["completed"], row.get("error")
    assert row["passed"], row
