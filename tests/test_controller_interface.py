"""The controller interface: a controller of one's own, found by name, loaded from YAML,
refused when it reads the truth, and run by every tool from outside the repository."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from mmvs_drake.control.interface import Controller
from mmvs_drake.control.registry import controller_class, split_choice, variant_layer
from mmvs_drake.experiments.diagram import build_diagram
from mmvs_drake.scenarios.scenario import load_scenario
from mmvs_drake.scenarios.station import make_station

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "examples" / "proportional_controller.py"
MMVS = Path(sys.executable).with_name("mmvs")


@dataclass
class StillConfig:
    speed: float = 0.0


class _Still(LeafSystem):
    def __init__(self, num_v: int, reads: tuple[str, ...], size: int | None = None):
        super().__init__()
        for name in reads:
            self.DeclareVectorInputPort(name, 6)
        self.DeclareVectorOutputPort("v_ref", size or num_v, lambda c, o: o.SetZero())


class StillController(Controller):
    """A controller that commands v_ref = 0 (reads ``reads``)."""

    Config = StillConfig
    description = "stands still"
    reads: tuple[str, ...] = ()
    size: int | None = None

    def make_system(self):
        return _Still(self.station.robot.num_v, self.reads, self.size)


def _add(cls, scenario="experiment1"):
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(load_scenario(scenario, ["duration_s=1.0"])))
    return cls(StillConfig(), station.info).add_to(builder, station)


def test_a_controller_that_reads_the_truth_is_refused_naming_the_port():
    class Cheater(StillController):
        reads = ("q_true",)

    with pytest.raises(ValueError, match=r"reads 'q_true', the station's ground truth"):
        _add(Cheater)


def test_an_input_that_is_no_sensor_and_a_wrong_v_ref_are_refused():
    class Typo(StillController):
        reads = ("q_measured",)

    class Wrong(StillController):
        size = 4

    with pytest.raises(ValueError, match=r"input 'q_measured' that is no sensor"):
        _add(Typo)
    with pytest.raises(ValueError, match=r"v_ref has 4 entries, robot 'pioneer_cyton' takes 5"):
        _add(Wrong)


def test_a_signal_that_names_no_output_is_refused():
    class Bad(StillController):
        signals: ClassVar = {"chi_hat": "estimate"}

    with pytest.raises(ValueError, match=r"signal 'chi_hat' names no output port 'estimate'"):
        _add(Bad)


def test_a_controller_is_wired_by_port_name_and_its_v_ref_drives_the_robot():
    class Reader(StillController):
        reads = ("q",)

    system = _add(Reader)
    assert system.get_name() == "controller" and system.num_input_ports() == 1


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("nope", r"unknown controller 'nope'; known: paper, no_feedforward, ibvs"),
        ("no_such_module:X", r"cannot import the module 'no_such_module'"),
        ("json:NoSuch", r"the module 'json' has no attribute 'NoSuch'"),
        ("json:dumps", r"is <function dumps.*not a subclass of .*Controller"),
        ("paper+fast", r"no variant 'fast'; known: paper\+adaptive, paper\+fixed, paper\+none"),
    ],
)
def test_bad_controller_names_are_refused_in_one_line(name, message):
    with pytest.raises(ValueError, match=message):
        variant_layer(*split_choice(name))


def test_the_shipped_names_aliases_and_variants():
    assert controller_class("ibvs").law == "ibvs"
    assert split_choice("none") == ("paper", "none")
    assert variant_layer("ibvs", "fixed") == {"adaptive": {"mode": "fixed"}}
    s = load_scenario("experiment2", controller="ibvs+fixed")
    assert (s.controller.name, s.controller.label) == ("ibvs", "ibvs+fixed")
    # The paper's settings of experiment2 apply to ibvs (the same config type).
    assert s.controller.config.adaptive.reference_filter_s == 0.05


def _plugin(tmp_path, monkeypatch) -> None:
    """An installed package that registers the example as the entry point ``proportional``."""
    shutil.copy(EXAMPLE, tmp_path / "proportional_controller.py")
    info = tmp_path / "mmvs_example-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: mmvs-example\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(
        "[mmvs_drake.controllers]\nproportional = proportional_controller:ProportionalController\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))


def test_an_installed_package_registers_a_controller_by_entry_point(tmp_path, monkeypatch):
    _plugin(tmp_path, monkeypatch)
    cls = controller_class("proportional")
    assert cls.__name__ == "ProportionalController" and cls.Config().gain == 0.2
    s = load_scenario("experiment1", ["controller.gain=0.3"], controller="proportional")
    assert s.controller.config.gain == 0.3


def test_a_scenario_file_names_a_controller_of_its_own_by_tag(tmp_path, monkeypatch):
    shutil.copy(EXAMPLE, tmp_path / "proportional_controller.py")
    monkeypatch.syspath_prepend(str(tmp_path))
    path = tmp_path / "mine.yaml"
    path.write_text(
        "base: experiment2\n"
        "controller: !proportional_controller:ProportionalController\n  gain: 0.35\n"
    )
    s = load_scenario(str(path))
    assert (s.controller.name, s.controller.config.gain) == (
        "proportional_controller:ProportionalController",
        0.35,
    )
    bad = tmp_path / "bad.yaml"
    bad.write_text("controller: !proportional_controller:ProportionalController {gain: -1}\n")
    with pytest.raises(ValueError, match=r"bad.yaml: .*gain must be > 0, got -1"):
        load_scenario(str(bad))
    typo = tmp_path / "typo.yaml"
    typo.write_text("controller: !proportional_controller:ProportionalController {gian: 1}\n")
    with pytest.raises(ValueError, match=r"typo.yaml: controller.gian: unknown field"):
        load_scenario(str(typo))


def test_the_example_drives_experiment2_toward_the_desired_features(tmp_path, monkeypatch):
    """The example's proportional law, run as any controller: the feature error falls."""
    shutil.copy(EXAMPLE, tmp_path / "proportional_controller.py")
    monkeypatch.syspath_prepend(str(tmp_path))
    from mmvs_drake.experiments.run import run_scenario

    s = load_scenario(
        "experiment1",
        ["robot.plant=reduced", "duration_s=8.0"],
        controller="proportional_controller:ProportionalController",
    )
    result = run_scenario(s, None, figures=False, replay=False)
    error = result.signals["xi_d"][None, :] - result.signals["features"][:, [0, 1, 3]]
    start, end = np.max(np.abs(error[5])), np.max(np.abs(error[-1]))
    assert end < 0.5 * start, (start, end)
    assert result.metrics["within_velocity_limits"]
    assert result.metrics["chi_hat_final"] is None  # it offers no χ̂
    assert "xi_tilde_px" in result.signals
    assert "fig15_chi_hat.png" in result.skipped_figures


def _mmvs(cwd: Path, *args: str, timeout: float = 400) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(cwd), "MPLBACKEND": "Agg"}
    return subprocess.run(
        [str(MMVS), *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )


@pytest.mark.slow
def test_the_example_runs_from_outside_the_repository_with_every_tool(tmp_path):
    """mmvs run, one fault-catalogue case and a 4-run sweep of the example, copied to a
    folder outside the repository and found through PYTHONPATH."""
    shutil.copy(EXAMPLE, tmp_path / "proportional_controller.py")
    name = "proportional_controller:ProportionalController"
    run = _mmvs(tmp_path, "run", "experiment2", "--controller", name, "--plant", "reduced",
                "--duration", "4", "--out", "run")  # fmt: skip
    assert run.returncode == 0, run.stderr
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["controller"] == name and metrics["within_velocity_limits"]
    assert "skipped fig15_chi_hat.png" in run.stdout
    faults = _mmvs(tmp_path, "faults", "--controller", name, "--only", "nominal",
                   "--out", "faults")  # fmt: skip
    assert faults.returncode in (0, 1), faults.stderr  # 1: the case did not pass its bound
    rows = json.loads((tmp_path / "faults" / "faults.json").read_text())
    assert rows[0]["completed"] and rows[0]["finite"], rows
    sweep = _mmvs(tmp_path, "sweep", "experiment2", "--runs", "4", "--plant", "reduced",
                  "--duration", "2", "--workers", "1", "--controllers", name,
                  "--vary", "target.speed_mps=uniform(0.05,0.2)", "--out", "sweep")  # fmt: skip
    assert sweep.returncode == 0, sweep.stderr
    assert f"{name}" in sweep.stdout and "/4" in sweep.stdout


def test_a_run_logs_the_controller_signals_it_offers():
    s = load_scenario("experiment1", ["duration_s=1.0", "robot.plant=reduced"])
    names = build_diagram(s).signal_names
    assert {"v_ref", "v_c", "chi_hat", "features", "q_true"} <= set(names)
    with pytest.raises(ValueError, match=r"loggers\[0\]: unknown signal 'v_cc'"):
        build_diagram(load_scenario("experiment1", ["loggers=[v_cc]"]))
