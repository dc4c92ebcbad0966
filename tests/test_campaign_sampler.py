"""The campaign's sampler: distributions, their errors, and reproducible cases."""

import re

import numpy as np
import pytest

from mmvs_drake.campaigns.sampler import (
    Distribution,
    parse_distribution,
    parse_vary,
    run_seed,
    sample_cases,
    set_text,
)
from mmvs_drake.scenarios.scenario import load_scenario

VARY = dict(
    parse_vary(text)
    for text in (
        "camera.noise_std_px=uniform(0,2)",
        "controller.initial_chi_error=normal(0, 0.2)",
        "target.path=choice(arc, straight)",
        "q0[2]=[-0.3, 0.0, 0.3]",
    )
)


def test_distributions_parse_to_their_kind_and_arguments():
    assert parse_distribution("uniform(0,2)") == Distribution("uniform", (0.0, 2.0))
    assert parse_distribution(" normal(1.5, 0.25) ") == Distribution("normal", (1.5, 0.25))
    assert parse_distribution("choice(1, 2.5)") == Distribution("choice", (1.0, 2.5))
    assert parse_distribution("choice(arc, 3)") == Distribution("choice", ("arc", "3"))
    assert parse_distribution("[0.1, 0.2]") == Distribution("list", (0.1, 0.2))
    assert parse_distribution("choice(true, false)").args == (True, False)


@pytest.mark.parametrize(
    "text, message",
    [
        ("k=uniform(2,1)", "uniform\\(a,b\\) needs a < b"),
        ("k=normal(0,-1)", "normal\\(m,s\\) needs s > 0"),
        ("k=uniform(0)", "uniform: expects two finite numbers"),
        ("k=uniform(a,b)", "expects two finite numbers"),
        ("k=gamma(1,2)", "'gamma\\(1,2\\)' is not a distribution"),
        ("k=[]", "expects one or more scalar values"),
        ("k=0.5", "is not a distribution"),
        ("k", "--vary expects KEY=DIST"),
        ("q0[-1]=uniform(0,1)", "KEY must be a scenario field's dotted path"),
    ],
)
def test_a_bad_vary_is_refused_naming_it(text, message):
    with pytest.raises(ValueError, match=message):
        parse_vary(text)


def test_cases_are_reproducible_and_independent_of_the_run_count_and_other_keys():
    a, b = sample_cases(VARY, 40, 11), sample_cases(VARY, 40, 11)
    assert a == b
    assert sample_cases(VARY, 10, 11) == a[:10]  # extending a campaign keeps its cases
    other = sample_cases(VARY, 40, 12)
    assert all(x.values != y.values for x, y in zip(a, other, strict=True))
    # One key fewer: the other keys' values and the seeds stay.
    fewer = {k: v for k, v in VARY.items() if k != "controller.initial_chi_error"}
    for x, y in zip(a, sample_cases(fewer, 40, 11), strict=True):
        assert y.seed == x.seed
        assert y.values == {
            k: v for k, v in x.values.items() if k != "controller.initial_chi_error"
        }
    seeds = [c.seed for c in a]
    assert len(set(seeds)) == len(seeds) and seeds[3] == run_seed(11, 3)


def test_sampled_values_follow_their_distributions():
    cases = sample_cases(VARY, 2000, 5)
    noise = np.array([c.values["camera.noise_std_px"] for c in cases])
    chi = np.array([c.values["controller.initial_chi_error"] for c in cases])
    paths = [c.values["target.path"] for c in cases]
    heading = [c.values["q0[2]"] for c in cases]
    assert 0.0 <= noise.min() and noise.max() < 2.0
    # Uniform(0, 2): mean 1, std 2/sqrt(12); 2000 samples: the mean within 4 standard errors.
    assert abs(noise.mean() - 1.0) < 4 * (2 / np.sqrt(12)) / np.sqrt(2000)
    assert abs(chi.mean()) < 4 * 0.2 / np.sqrt(2000)
    assert abs(chi.std() - 0.2) < 0.02
    assert set(paths) == {"arc", "straight"}
    assert abs(paths.count("arc") - 1000) < 4 * np.sqrt(2000 * 0.25)
    assert heading[:6] == [-0.3, 0.0, 0.3, -0.3, 0.0, 0.3]  # a list, in turn


def test_sampled_values_load_as_overrides_exactly():
    case = sample_cases(VARY, 3, 2)[1]
    overrides = [set_text(k, v) for k, v in case.values.items()]
    scenario = load_scenario("experiment2", overrides)
    assert scenario.camera.noise_std_px == case.values["camera.noise_std_px"]  # bit for bit
    assert (
        scenario.controller.config.initial_chi_error == case.values["controller.initial_chi_error"]
    )
    assert scenario.q0[2] == case.values["q0[2]"]
    assert set_text("a", 1e-05) == "a=1.0e-05" and float("1.0e-05") == 1e-05
    assert set_text("b", True) == "b=true"


@pytest.mark.parametrize("runs, seed", [(0, 1), (2, -1), (1.5, 1)])
def test_bad_runs_or_seed_are_refused(runs, seed):
    with pytest.raises(ValueError, match="--runs|--seed"):
        sample_cases(VARY, runs, seed)


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--vary", "q0[2]=gamma(1,2)"], "'gamma\\(1,2\\)' is not a distribution"),
        (
            ["--vary", "target.speed_mps=uniform(0,1)", "--vary", "target.speed_mps=[1]"],
            "a key is given twice",
        ),
        (["--set", "camera.noise_std_px=-1"], "camera.noise_std_px must be >= 0"),
        (["--vary", "q0[9]=uniform(0,1)"], "--vary q0\\[9\\]: index 9 is out of range: q0 has 6"),
        (["--vary", "target.speeed=uniform(0,1)"], "target.speeed is not a field"),
    ],
)
def test_sweep_refuses_bad_arguments_before_it_starts_a_cluster(tmp_path, capsys, extra, message):
    from mmvs_drake.experiments.cli import main

    out = tmp_path / "sweep"
    assert main(["sweep", "experiment2", "--runs", "2", "--out", str(out), *extra]) == 2
    assert re.search(message, capsys.readouterr().err)
    assert not out.exists()  # no folder left behind to refuse the corrected command


def test_sweep_refuses_an_unknown_controller(capsys):
    from mmvs_drake.experiments.cli import main

    with pytest.raises(SystemExit):
        main(["sweep", "experiment2", "--runs", "2", "--out", "x", "--controllers", "pid"])
    assert "unknown controller 'pid'" in capsys.readouterr().err
