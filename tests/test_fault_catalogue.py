"""The fault catalogue: its cases on every robot, the pass rule, the table; `make test-all`
runs every case on every shipped robot."""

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
    run_catalogue,
)
from mmvs_drake.experiments.run import RunSpec
from mmvs_drake.robot.description import load_robot
from mmvs_drake.robot.limits import robot_limits
from mmvs_drake.scenarios.scenario import load_scenario

CATALOGUE = load_catalogue()
ROBOTS = ("pioneer_cyton", "husky_ur5e", "mecanum_cyton")
#: The cases that fail on a robot for a reason found and left open (docs/faults.md, the
#: catalogue per robot): the long test requires exactly these to fail, so one that starts
#: passing fails it too, and its entry goes.
#: (pioneer_cyton's reported-tight-fast-arc was one until its yaw acceleration limit came
#: down: docs/robots.md#acceleration-limits.)
OPEN_FAILURES: dict[str, set[str]] = {}


def test_the_catalogue_has_each_fault_mild_and_severe_and_the_reported_cases():
    names = {c.name for c in CATALOGUE.cases}
    for fault in ("noise", "latency", "drops", "occlusion", "marker-loss", "payload",
                  "odometry", "laser", "chi-error"):  # fmt: skip
        assert {f"{fault}-mild", f"{fault}-severe"} <= names, fault
    assert {"stale-camera", "stale-odometry", "stale-laser", "stale-laser-stuck"} <= names
    assert sum(c.level == "reported" for c in CATALOGUE.cases) == 5
    for case in CATALOGUE.cases:
        stated = case.bound_px is not None or case.stop_by_s is not None or case.safety_only
        assert case.why or not stated, case.name  # a bound, a stop or a rule is justified
        assert case.bound_px is None or case.bound_px >= CATALOGUE.bound_px, case.name
    duration = load_scenario(CATALOGUE.scenario, CATALOGUE.base_overrides).duration_s
    assert duration <= 20.0


@pytest.mark.parametrize("name", ROBOTS)
def test_every_case_is_sized_for_and_loads_on_every_robot(name):
    """One definition per case: its odometry lists have the robot's num_v entries, its
    payload is a fraction of the rating of the robot's own camera body; every case but the
    one meant to be refused loads on the robot."""
    robot = load_robot(name)
    ratings = robot_limits(robot).payload_rating_kg
    for case in CATALOGUE.cases:
        overrides = case.overrides_for(robot, CATALOGUE)
        spec = RunSpec(CATALOGUE.scenario, [*CATALOGUE.base_overrides, *overrides], robot=name)
        if case.expect_error:
            with pytest.raises(ValueError, match=case.expect_error):
                spec.load()
            continue
        scenario = spec.load()
        odometry = scenario.robot_faults.odometry
        if case.odometry is not None:
            assert len(odometry.v_noise_std) == len(odometry.v_bias) == robot.num_v
            assert odometry.v_bias[robot.num_platform_v - 1] == case.odometry.yaw_rate_bias
        if case.payload is not None:
            payload = scenario.robot_faults.payload
            assert payload.body == robot.description.camera_body
            expected = case.payload.rating_fraction * ratings[payload.body]
            assert payload.mass_kg == pytest.approx(expected, rel=1e-6)
        assert scenario.obstacle_scene.enabled == case.obstacle, case.name


def _signals(n=100, v=0.1, stopped_from=None, xi_error=1.0):
    t = np.arange(n) * 0.04
    stopped = np.zeros(n)
    if stopped_from is not None:
        stopped[t >= stopped_from] = 1.0
    speed = np.where(stopped > 0, 0.0, v)
    return {
        "t": t,
        "xi_d": np.zeros(3),
        "features": np.full((n, 4), xi_error + 3.0),  # the camera's: off by its noise
        "features_true": np.full((n, 4), xi_error),
        "xi_valid": 1.0 - stopped,
        "v_ref": np.tile([0.1, 0.1, 0.1, 0.1, 0.1], (n, 1)),
        "v_cmd": np.tile([0.1, 0.1, 0.1, 0.1, 0.1], (n, 1)),
        "v": np.outer(speed, np.ones(5)),
        "obstacle_clearance": np.full(n, 0.3),
        "chi_hat": np.tile([0.2, 0.2, 0.0, 1.0, 0.0, 1.0], (n, 1)),
        "stopped": stopped,
        "safety_stale": np.zeros(n),
    }


def test_the_pass_rule_on_hand_made_signals():
    scenario = load_scenario("experiment2")
    mild = FaultCase(name="x", level="mild")
    row = judge(_signals(), scenario, mild, 4.0)
    assert row["passed"] and row["final_error_px"] == 1.0  # the true error, not the camera's
    assert not judge(_signals(xi_error=5.0), scenario, mild, 4.0)["passed"]
    # Over the motors' no-load speed (1.05 × the 0.7 m/s limit): unsafe whatever the error.
    fast = _signals()
    fast["v"][10, 0] = 0.74
    assert not judge(fast, scenario, mild, 4.0)["passed"]
    fast["v"][10, 0] = 0.73  # within it: the motors', allowed
    assert judge(fast, scenario, mild, 4.0)["passed"]
    # A servo command over the limit: unsafe.
    over = _signals()
    over["v_cmd"][5, 0] = 0.71
    assert not judge(over, scenario, mild, 4.0)["passed"]
    # A target given up, then the robot still: stopped safely.
    lost = _signals(stopped_from=1.0)
    lost["features"][lost["stopped"] > 0] = np.nan
    lost["features_true"][lost["stopped"] > 0] = 50.0
    row = judge(lost, scenario, mild, 4.0)
    assert row["passed"] and row["stopped_at_s"] == pytest.approx(1.0)
    assert row["stop_cause"] == "target given up"
    # Still moving 2 s after giving it up: not safe.
    lost["v"][-1, 1] = 0.02
    assert not judge(lost, scenario, mild, 4.0)["passed"]
    # A stale input: the watchdog's stop counts; a stop_by_s case must end in one.
    stale = _signals(xi_error=50.0)
    stale["safety_stale"][stale["t"] >= 2.0] = 1.0
    stale["v"][stale["t"] >= 2.5] = 0.0
    must_stop = FaultCase(name="s", level="severe", stop_by_s=3.0, why="w")
    row = judge(stale, scenario, must_stop, None)
    assert row["passed"] and row["stop_cause"] == "stale input"
    assert not judge(_signals(), scenario, must_stop, None)["passed"]  # it never stopped
    # NaN in the servos' command, χ̂ out of its box, or a collision.
    bad = _signals()
    bad["v_cmd"][3, 2] = np.nan
    assert not judge(bad, scenario, mild, 4.0)["passed"]
    box = _signals()
    box["chi_hat"][-1, 0] = -1.0
    assert not judge(box, scenario, mild, 4.0)["chi_hat_in_box"]
    hit = _signals()
    hit["obstacle_clearance"][40] = -1e-4
    safety = FaultCase(name="off", level="reported", safety_only=True, why="w")
    assert not judge(hit, scenario, safety, None)["passed"]  # safety alone: clearance too
    assert judge(_signals(xi_error=50.0), scenario, safety, None)["passed"]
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
        "min_clearance_m": None, "chi_hat_in_box": True, "filter_active_fraction": 0.125,
        "final_error_px": 1.234,
        "stopped_at_s": None, "recovered": None, "bound_px": 4.0, "passed": True,
    }  # fmt: skip
    stop = {**passed, "name": "stale-camera", "stopped_at_s": 8.12, "stop_cause": "stale input",
            "stopped_safely": True, "stop_by_s": 10.0, "bound_px": None}  # fmt: skip
    safety = {**passed, "name": "reported-avoidance-off", "final_error_px": 30.0,
              "safety_only": True, "bound_px": None}  # fmt: skip
    table = faults_markdown([*rows, passed, stop, safety]).splitlines()
    cells = [c.strip() for c in re.split(r"(?<!\\)\|", table[3])[1:-1]]
    assert cells == ["noise-mild", "mild", "yes", "yes", "0.812", "0.9", "0.00441", "—", "yes",
                     "12 %", "1.23 px", "4 px", "yes"]  # fmt: skip
    cells = [c.strip() for c in re.split(r"(?<!\\)\|", table[4])[1:-1]]
    assert cells[-3:] == ["stale input → stopped at 8.1 s, at rest", "at rest by 10 s", "yes"]
    cells = [c.strip() for c in re.split(r"(?<!\\)\|", table[5])[1:-1]]
    assert cells[-3:] == ["30 px", "safety", "yes"]  # judged on safety, not on a bound
    assert re.split(r"(?<!\\)\|", table[2])[1].strip() == "a\\|b"
    assert table[-1] == "3 of 4 cases passed."


def test_mmvs_faults_counts_one_case_in_the_singular(tmp_path, monkeypatch, capsys):
    row = {"name": "noise-mild", "level": "mild", "completed": True, "passed": True}
    monkeypatch.setattr(faults, "run_catalogue", lambda catalogue, progress, jobs: [row])
    args = argparse.Namespace(
        catalogue=None,
        scenario=None,
        robot=None,
        controller=None,
        only=["noise-mild"],
        out=str(tmp_path),
        jobs=1,
    )
    assert faults.cmd_faults(args) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "mmvs faults experiment2: 1 case" and "1 of 1 case passed." in out


@pytest.mark.slow
@pytest.mark.long
@pytest.mark.parametrize("robot", ROBOTS)
def test_the_catalogue_passes_on_every_robot(robot):
    """Every case (20 or 30 s simulated) passes on each shipped robot but its
    :data:`OPEN_FAILURES`, two at a time (the CI machine's 2 cores;
    docs/performance.md#the-fault-catalogue); `make test-all` runs it."""
    catalogue = load_catalogue()
    catalogue.robot = robot
    rows = run_catalogue(catalogue, jobs=2)
    failed = {
        r["name"]: r.get("error") or r.get("final_error_px") for r in rows if not r["passed"]
    }
    assert set(failed) == OPEN_FAILURES.get(robot, set()), failed
    refused = [r for r in rows if r["name"] == "reported-payload-5kg"]
    assert refused and refused[0]["refused"]


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--robot", "nobody"], "unknown robot 'nobody'"),
        (["--controller", "nope"], "--controller nope: unknown controller 'nope'"),
        (["nosuch"], "unknown scenario 'nosuch'"),
        (["--only", "no-such-case"], "--only: unknown case(s) ['no-such-case']"),
    ],
)
def test_mmvs_faults_refuses_a_bad_robot_controller_or_case_before_any_run(argv, words, capsys):
    """One line and exit 2, not a failed row per case (a robot was run case by case)."""
    from mmvs_drake.experiments.cli import main

    assert main(["faults", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("mmvs: error: ") and words in err and "\n" not in err, err
