"""Campaigns end to end: on a LocalCluster, on a scheduler and two workers started as
separate processes (the same table), resumed, replayed alone.

Six short runs of Experiment II started on target (ξ(0) = ξd), so that 3 s suffice
for the pass rule to mean something; the sixth has a camera latency of −1 frame, which
the scenario refuses: a row with its error, the campaign goes on.
"""

import gc
import json
import shlex
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from processes import dask_cluster

from mmvs_drake.campaigns import table
from mmvs_drake.campaigns.runner import CampaignSpec, run_campaign
from mmvs_drake.campaigns.sampler import parse_vary, sample_cases
from mmvs_drake.experiments.cli import main

VARY = [
    "camera.noise_std_px=uniform(0,2)",
    "controller.initial_chi_error=uniform(-0.5,0.5)",
    "target.speed_mps=uniform(0.05,0.4)",
    "q0[2]=uniform(-0.3,0.3)",
    "camera.latency_frames=[0, 0, 0, 0, 0, -1]",
]
SETS = ["xi0_px=[0.0, -50.0, 50.0]"]
SEED = 17


def _sweep_argv(out: Path, runs: int = 6, *extra: str) -> list[str]:
    argv = ["sweep", "experiment2", "--runs", str(runs), "--out", str(out), "--seed", str(SEED)]
    argv += ["--plant", "reduced", "--duration", "3", "--set", SETS[0]]
    for text in VARY:
        argv += ["--vary", text]
    return argv + list(extra)


@pytest.fixture(scope="module")
def local_campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp("campaign") / "local"
    assert main(_sweep_argv(out, 6, "--workers", "2")) == 0
    return out


@pytest.mark.slow
def test_a_campaign_on_a_local_cluster_has_one_judged_row_per_run(local_campaign):
    frame = pd.read_parquet(local_campaign / "runs.parquet")
    cases = sample_cases(dict(parse_vary(t) for t in VARY), 6, SEED)
    assert list(frame["index"]) == list(range(6))
    assert list(frame["seed"]) == [c.seed for c in cases]
    for key in (
        "camera.noise_std_px",
        "q0[2]",
        "controller.initial_chi_error",
        "target.speed_mps",
    ):
        assert list(frame[f"vary:{key}"]) == [c.values[key] for c in cases]
    ran, failed = frame.iloc[:5], frame.iloc[5]
    # Every metric of a run is a column; every run that loaded completed and passed.
    for key in (
        "rms_feature_error_px",
        "fraction_features_valid",
        "final_max_abs_feature_error_px",
        "rms_velocity_tracking_error",
        "min_obstacle_clearance_m",
        "max_abs_v_ref",
        "chi_hat_final",
        "realtime_factor",
        "peak_v_ratio",
        "chi_hat_in_box",
        "judged_final_error_px",
        "bound_px",
        "chatter_v_ref",
        "chatter_v_ref_u",
        "v_ref_rate_at_limit_fraction_u",
    ):
        assert key in frame.columns, key
    assert ran["completed"].all() and ran["passed"].all() and ran["error"].isna().all()
    noise = ran["vary:camera.noise_std_px"].to_numpy()
    np.testing.assert_allclose(ran["bound_px"], 4.0 + 3.5 * np.maximum(0.0, noise - 0.5))
    assert (ran["judged_final_error_px"] < ran["bound_px"]).all()
    assert (ran["min_obstacle_clearance_m"] > 0).all() and (ran["sim_time_s"] == 3.0).all()
    assert not failed["completed"] and not failed["passed"]
    assert "camera.latency_frames must be >= 0, got -1" in failed["error"]
    assert not (local_campaign / "parts").exists() or not any((local_campaign / "parts").iterdir())
    spec = json.loads((local_campaign / "campaign.json").read_text())
    assert spec["vary"] == VARY and spec["seed"] == SEED


@pytest.mark.slow
def test_the_replay_command_of_a_row_reproduces_its_metrics(local_campaign, tmp_path):
    row = pd.read_parquet(local_campaign / "runs.parquet").iloc[2]
    argv = shlex.split(row["replay_command"])
    assert argv[:3] == ["mmvs", "run", "experiment2"] and "--seed" in argv
    out = tmp_path / "replay"
    assert main([*argv[1:], "--out", str(out)]) == 0
    gc.collect()  # the run's Drake objects go here, not in a Dask thread of a later test
    metrics = json.loads((out / "metrics.json").read_text())
    for key in (
        "final_max_abs_feature_error_px",
        "rms_velocity_tracking_error",
        "min_obstacle_clearance_m",
    ):
        assert metrics[key] == row[key], key  # bit for bit


@pytest.mark.slow
def test_a_scheduler_and_two_worker_processes_give_the_same_table(local_campaign, tmp_path):
    out = tmp_path / "remote"
    with dask_cluster(tmp_path, workers=2) as (address, _):
        assert main(_sweep_argv(out, 6, "--scheduler", address)) == 0
    local = table.comparable(table.read_table(local_campaign))
    remote = table.comparable(table.read_table(out))
    pd.testing.assert_frame_equal(local, remote)
    workers = set(table.read_table(out)["worker"].dropna())
    assert workers.isdisjoint(set(table.read_table(local_campaign)["worker"].dropna()))


@pytest.mark.slow
def test_a_rerun_skips_the_runs_it_has_and_refuses_another_campaign(local_campaign, tmp_path):
    out = tmp_path / "resumed"
    full = table.read_table(local_campaign)
    # An interrupted campaign: four rows written, no runs.parquet yet.
    (out / "parts").mkdir(parents=True)
    (out / "campaign.json").write_text((local_campaign / "campaign.json").read_text())
    table.write_part(full.iloc[[0, 2, 3, 5]].to_dict("records"), out)
    spec = CampaignSpec(
        "experiment2",
        runs=7,
        vary=VARY,
        seed=SEED,
        sets=SETS,
        plant="reduced",
        duration_s=3.0,
        save_signals=True,
    )
    result = run_campaign(spec, out, workers=1)
    assert (result.ran, result.skipped) == (3, 4)
    frame = table.read_table(out)
    assert list(frame["index"]) == list(range(7))
    # The rows it had are kept as they were (their wall times too); the new ones match.
    pd.testing.assert_frame_equal(
        frame.iloc[[0, 2, 3, 5]], full.iloc[[0, 2, 3, 5]], check_dtype=False
    )
    pd.testing.assert_frame_equal(
        table.comparable(frame.iloc[[1, 4]]),
        table.comparable(full.iloc[[1, 4]]),
        check_dtype=False,
    )
    saved = sorted(p.name for p in (out / "signals" / "paper+adaptive").glob("*.npz"))
    assert saved == ["00001.npz", "00004.npz", "00006.npz"]  # the new runs that completed
    again = run_campaign(spec, out, workers=1)
    assert (again.ran, again.skipped) == (0, 7)
    history = [json.loads(line) for line in (out / "history.jsonl").read_text().splitlines()]
    assert [(h["ran"], h["skipped"], h["interrupted"]) for h in history] == [
        (3, 4, False),
        (0, 7, False),
    ]
    other = CampaignSpec(
        "experiment2", runs=7, vary=VARY[:2], seed=SEED, sets=SETS, plant="reduced", duration_s=3.0
    )
    with pytest.raises(ValueError, match=r"holds another campaign \(vary: "):
        run_campaign(other, out, workers=1)
