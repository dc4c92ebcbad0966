"""The benchmark table of ``mmvs bench``: each figure judged against its target.

Times are printed, never asserted (a shared machine makes wall-clock asserts flaky):
these tests check the judgement and that a short run reports every figure.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from mmvs_drake.benchmarks.targets import Figure
from mmvs_drake.experiments.cli import main


def test_a_figure_is_met_on_the_side_of_its_target():
    assert Figure("speed", 120.0, "×", 100).met == "yes"
    assert Figure("speed", 99.9, "×", 100).met == "no"
    assert Figure("memory", 180.0, "MiB", 200, at_least=False).met == "yes"
    assert Figure("memory", 201.0, "MiB", 200, at_least=False).met == "no"
    assert Figure("throughput", 3000.0, "runs/h/core").met == "—"
    assert Figure("memory", 180.0, "MiB", 200, at_least=False).row() == (
        "| memory | 180 MiB | ≤ 200 MiB | yes |"
    )


def test_bench_prints_every_geometric_figure_beside_its_target(capsys):
    assert main(["bench", "targets", "--duration", "1", "--skip-rendered"]) == 0
    out = capsys.readouterr().out
    rows = {
        m.group(1): m.groups()[1:]
        for m in re.finditer(r"^\| ([^|]+) \| ([^|]+) \| ([^|]*) \| (\S+) \|$", out, re.M)
    }
    expected = {
        "Experiment II, reduced + geometric": "≥ 100 ×",
        "Experiment II, multibody + geometric": "≥ 30 ×",
        "peak memory, geometric runs": "≤ 200 MiB",
        "the loop's Python per camera frame": "≤ 0.3 ms",
        "campaign throughput, reduced (60 s runs)": "",
        "campaign throughput, multibody (60 s runs)": "",
        "floor: reduced, every Python update skipped": "",
        "floor: multibody, every Python update skipped": "",
    }
    for name, target in expected.items():
        value, printed_target, met = rows[name]
        assert printed_target.strip() == target, name
        assert float(value.split()[0]) > 0, name
        assert met in ({"yes", "no"} if target else {"—"}), name


@pytest.mark.parametrize("argv", [["bench", "all", "--duration", "1"]])
def test_bench_all_takes_no_options(argv, capsys):
    assert main(argv) == 2
    assert "need a benchmark name" in capsys.readouterr().err


def test_the_floor_keeps_the_events_and_skips_the_work():
    from pydrake.systems.framework import LeafSystem

    from mmvs_drake.benchmarks.floor import skipped_updates
    from mmvs_drake.experiments.diagram import build_diagram
    from mmvs_drake.experiments.run import simulate
    from mmvs_drake.scenarios.scenario import load_scenario

    s = load_scenario("experiment2", ["robot.plant=reduced", "loggers=[v_ref, q]"])
    declare = LeafSystem.DeclarePeriodicDiscreteUpdateEvent
    with skipped_updates():
        skipped = simulate(build_diagram(s), 2.0)
    assert LeafSystem.DeclarePeriodicDiscreteUpdateEvent is declare  # restored
    run = simulate(build_diagram(s), 2.0)
    # The same event times, hence the same steps; no block at work, so no command.
    assert skipped.simulator.get_num_steps_taken() == run.simulator.get_num_steps_taken()
    assert abs(skipped.signals["v_ref"]).max() == 0.0
    assert abs(run.signals["v_ref"]).max() > 0.01
    assert abs(skipped.signals["q"] - skipped.signals["q"][0]).max() == 0.0


def test_the_noise_tradeoff_writes_its_table_figure_and_rows(tmp_path):
    """mmvs bench noise's outputs from made-up rows: a Markdown line per run, a small PNG,
    the rows as JSON; every ablation's overrides load; χ̂'s time on its box's edge."""
    from mmvs_drake.benchmarks.noise import ABLATIONS, edge_fraction, write_outputs
    from mmvs_drake.scenarios.scenario import load_scenario

    rows = [
        {"ablation": a, "noise_px": n, "true_error_px": e, "measured_error_px": 2 * e,
         "chatter_v_c_u": c / 2, "chatter_v_ref_u": c, "chatter_v_u": c / 3,
         "rate_at_limit_u": 0.0, "chi_hat_final": [0.2] * 6, "chi_hat_on_edge": 0.25}
        for a, e0, c0 in (("derived", 1.0, 0.004), ("paper", 2.0, 0.03))
        for n, e, c in ((0.5, e0, c0), (2.0, 2 * e0, 4 * c0))
    ]  # fmt: skip
    md, png, js = write_outputs(rows, tmp_path)
    lines = md.read_text().splitlines()
    assert len(lines) == 2 + len(rows) and "| paper " in lines[-1] and "25.0 %" in lines[-1]
    assert 0 < png.stat().st_size < 150_000
    assert json.loads(js.read_text()) == rows
    for _, overrides in ABLATIONS.values():
        load_scenario("experiment2", overrides)
    chi = np.array([[0.5, 0.5], [1.0, 0.5], [0.5, 0.0002], [0.5, 0.3]])
    assert edge_fraction(chi, [0.0, 0.0], [1.0, 1.0]) == 0.5
