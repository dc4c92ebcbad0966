"""Running a scenario: simulate an experiment's diagram and save what it logged.

A :class:`RunSpec` is a run as data (a scenario, its overrides, the robot, the controller,
the plant and camera, the duration and seed: what ``mmvs run`` takes), the public API by
which campaigns, the fault catalogue and benchmarks run. :func:`simulate` runs a built
:class:`~mmvs_drake.experiments.diagram.ExperimentDiagram` and returns its signals (a dict
of arrays sampled at the frame rate); :func:`run_scenario` adds the files of a run:
``signals.npz``, ``metrics.json``, the paper's figures (PNG) and ``replay.html``.

Signals (N samples at the frame rate; W is the world frame; num_q = 3 + n, num_v the
robot's):

================== ========== ================================================
name               shape      meaning
================== ========== ================================================
t                  N          time (s)
xi_d               3          desired features (px)
xi_valid           N          1 when both markers were seen
features           N×4        [u1, v1, u2, v2] (px) from the camera
features_true      N×4        the same, true: projected from the true camera pose (truth)
tag_poses_true     N×24       the tags' frames in C, [R_CG (9), p_CG (3)] per marker (truth)
v_ref, v           N×num_v    servo reference (the controller's), measured velocity
v_cmd              N×num_v    what the servos got: v_ref after the safety filter
safety_active      N          bits of the filter's constraints that changed v_ref (0: none)
safety_amount      N          its change, max |Δv|/limit
safety_stale       N          bits of the inputs its watchdog found stale (0: none)
q                  N×num_q    [x, y, ψ, θ1 …] as the controller got them (odometry)
q_true, v_true     N×num_q,   the plant's own q and v (equal to q, v without odometry
                   N×num_v    faults)
chi_true           l          the plant's reference χ (identified or exact)
target_p           N×3        true target point (midpoint of the markers) in W (m)
target_v           N×3        true target velocity in W (m/s)
p_WM               N×6        true marker positions in W (m)
target_positions   N×4        the target's [x, y, ψ, mast_height] (for the replay)
obstacle_clearance N          platform footprint to obstacle surface (m); NaN without
obstacle           4          [x, y, radius, height] of the obstacle (NaN without)
laser_distance     N          the range sensor's d (m)
================== ========== ================================================

and the controller's own, where it offers them (the paper's: ``xi`` [u1, v1, v2] it
used, ``v_c`` (N×num_v) its kinematic command, ``chi_hat`` (N×l), ``target_p_hat``,
``target_v_hat`` (N×3, α-β), ``arm_manipulability``, ``visual_manipulability``,
``stopped``, ``searching`` …; the PBVS's ``pose_estimate``, ``pose_error``:
:attr:`~mmvs_drake.control.interface.Controller.signals`).
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import json
import os
import shlex
import shutil
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import Context
from tqdm import tqdm

from mmvs_drake.experiments.diagram import (
    ExperimentDiagram,
    Extension,
    build_diagram,
    signal_ports,
)
from mmvs_drake.experiments.metrics import (
    CONTROLLER_METRIC_SIGNALS,
    METRIC_SIGNALS,
    footprint_clearance,
    run_metrics,
)
from mmvs_drake.experiments.signals import FIGURE_SIGNALS, REPLAY_SIGNALS, missing_signals
from mmvs_drake.scenarios.scenario import Scenario, load_scenario, reference_chi, scenario_yaml


@dataclass
class RunSpec:
    """One run as data: what ``mmvs run`` takes (docs/architecture.md#runs).

    Attributes
    ----------
    scenario : a shipped scenario's name or a YAML path, or a list of them (layered).
    overrides : ``--set KEY=VALUE`` texts.
    robot : ``--robot NAME`` (None: the scenario's).
    controller : ``--controller NAME`` (``paper+fixed``, ``module:attribute``; None: the
        scenario's).
    plant : ``--plant multibody|reduced`` (None: the scenario's).
    camera : ``--camera geometric|rendered`` (None: the scenario's).
    duration_s : ``--duration S`` (None: the scenario's).
    seed : ``--seed N``: the run's and the camera's seed (None: the scenario's).
    """

    scenario: str | list[str] = "experiment2"
    overrides: list[str] = field(default_factory=list)
    robot: str | None = None
    controller: str | None = None
    plant: str | None = None
    camera: str | None = None
    duration_s: float | None = None
    seed: int | None = None

    def all_overrides(self) -> list[str]:
        """The ``--set`` layers of the run: the plant and camera chosen, the overrides, then
        the seed and the duration."""
        texts = [f"robot.plant={self.plant}"] if self.plant else []
        texts += [f"camera.model={self.camera}"] if self.camera else []
        texts += list(self.overrides)
        if self.seed is not None:
            texts += [f"seed={self.seed}", f"camera.seed={self.seed}"]
        if self.duration_s is not None:
            texts.append(f"duration_s={self.duration_s!r}")
        return texts

    def load(self) -> Scenario:
        """The scenario of this run (:func:`~mmvs_drake.scenarios.scenario.load_scenario`)."""
        return load_scenario(
            self.scenario, self.all_overrides(), robot=self.robot, controller=self.controller
        )

    def args(self) -> list[str]:
        """The ``mmvs run`` arguments that make this run (floats by their ``repr``)."""
        names = [self.scenario] if isinstance(self.scenario, str) else list(self.scenario)
        args = ["run", *names]
        for flag, value in (
            ("--robot", self.robot),
            ("--controller", self.controller),
            ("--plant", self.plant),
            ("--camera", self.camera),
        ):
            if value is not None:
                args += [flag, value]
        if self.duration_s is not None:
            args += ["--duration", repr(float(self.duration_s))]
        if self.seed is not None:
            args += ["--seed", str(self.seed)]
        for text in self.overrides:
            args += ["--set", text]
        return args


@dataclass
class Simulation:
    """A finished simulation of an experiment: its signals and what produced them."""

    signals: dict[str, np.ndarray]
    wall_time_s: float
    simulator: Simulator
    context: Context


def simulate(
    experiment: ExperimentDiagram, duration_s: float | None = None, progress: bool = False
) -> Simulation:
    """Simulates ``experiment`` from its initial conditions with the scenario's
    ``simulator_config`` (``ApplySimulatorConfig``)."""
    s = experiment.scenario
    duration = s.duration_s if duration_s is None else duration_s
    simulator = Simulator(experiment.diagram)
    ApplySimulatorConfig(s.simulator_config, simulator)
    if s.robot_faults.payload is not None:
        # A payload changes a mass parameter of the plant: the station applies it after
        # each step from its time on (no system can change the plant's parameters).
        simulator.set_monitor(experiment.station.fault_monitor)
    context = simulator.get_mutable_context()
    experiment.set_initial_conditions(context)
    simulator.Initialize()
    # The diagram's objects live as long as the run: the garbage collector's
    # generation-2 passes over them cost about 12 % of a geometric run's time
    # (Experiment II, reduced plant), so they are frozen out of its view. No
    # gc.collect() first: it took 0.1 s per run in a campaign's worker (85,000
    # objects), and garbage frozen with the rest is collected after the unfreeze.
    gc.freeze()
    try:
        wall = _advance(simulator, duration, progress)
    finally:
        gc.unfreeze()
    return Simulation(collect_signals(experiment, context), wall, simulator, context)


def _advance(simulator: Simulator, duration: float, progress: bool) -> float:
    """``simulator.AdvanceTo(duration)`` in 50 slices (a progress bar); returns the wall s."""
    start = time.perf_counter()
    step = max(duration / 50.0, 0.5)
    t = 0.0
    with tqdm(
        total=duration,
        unit="sim s",
        disable=None if progress else True,
        bar_format=_BAR,
        file=sys.stderr,
    ) as bar:
        while t < duration - 1e-9:
            t = min(t + step, duration)
            simulator.AdvanceTo(t)
            bar.update(t - bar.n)
    return time.perf_counter() - start


def add_run_arguments(p: argparse.ArgumentParser, with_options: bool = True) -> None:
    """The scenario argument, ``--set``, ``--robot``, ``--controller`` and (``with_options``)
    the run options."""
    p.add_argument(
        "scenario",
        nargs="+",
        help="scenario name (e.g. experiment1) or YAML path; several are layered in order",
    )
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario field")
    p.add_argument(
        "--robot",
        metavar="NAME",
        help="run on this robot (a name from mmvs list, or a description file NAME.yaml): "
        "its layer is laid under the scenario",
    )
    p.add_argument(
        "--controller",
        metavar="NAME",
        help="the controller: a name from mmvs list (paper, ibvs+fixed, …), a plugin's name "
        "or module:attribute (docs/controllers.md)",
    )
    if with_options:
        p.add_argument(
            "--plant", choices=("multibody", "reduced"), help="robot plant (robot.plant)"
        )
        p.add_argument(
            "--camera", choices=("geometric", "rendered"), help="camera model (camera.model)"
        )
        p.add_argument("--duration", type=float, metavar="S", help="simulated time (s)")
        p.add_argument("--seed", type=int, metavar="N", help="seed of the run and the camera")


def spec_from_args(args: argparse.Namespace) -> RunSpec:
    """The :class:`RunSpec` of the arguments of :func:`add_run_arguments`."""
    return RunSpec(
        scenario=list(args.scenario),
        overrides=list(args.set or []),
        robot=getattr(args, "robot", None),
        controller=getattr(args, "controller", None),
        plant=getattr(args, "plant", None),
        camera=getattr(args, "camera", None),
        duration_s=getattr(args, "duration", None),
        seed=getattr(args, "seed", None),
    )


def parse_run_command(command: str) -> RunSpec:
    """The :class:`RunSpec` of a ``mmvs run …`` command line (a campaign row's replay).

    Raises
    ------
    ValueError
        A command that is not ``mmvs run`` with valid arguments.
    """
    words = shlex.split(command)
    if words[:2] != ["mmvs", "run"]:
        raise ValueError(f"not an mmvs run command: {command!r}")
    parser = argparse.ArgumentParser(prog="mmvs run", exit_on_error=False, add_help=False)
    add_run_arguments(parser)
    parser.add_argument("--out")
    parser.add_argument("--video-fps", type=float)
    try:
        return spec_from_args(parser.parse_args(words[2:]))
    except (argparse.ArgumentError, SystemExit) as err:
        raise ValueError(f"{command!r}: {err}") from None


#: Progress bar: simulated seconds, wall time and the realtime factor.
_BAR = "  {l_bar}{bar:30}| {n:.1f}/{total:.1f} s sim  {elapsed} wall  ({rate_noinv_fmt})"


def collect_signals(experiment: ExperimentDiagram, root_context: Context) -> dict[str, np.ndarray]:
    """The loggers' data as the arrays described in the module docstring.

    Signals the scenario does not log are left out, with those derived from them.
    """
    s = experiment.scenario
    robot = s.robot_model()
    t, logs = experiment.signal_logs(root_context)
    n = len(t)
    signals = {"t": t, "xi_d": np.asarray(s.xi_d_px, dtype=float)}
    signals["chi_true"] = reference_chi(s)
    obstacle = s.obstacle_scene
    signals["obstacle"] = (
        np.array([*obstacle.center_xy, obstacle.radius_m, obstacle.height_m])
        if obstacle.enabled
        else np.full(4, np.nan)
    )
    if "valid" in logs:
        signals["xi_valid"] = np.all(logs["valid"] > 0.5, axis=1).astype(float)
    if "p_WM" in logs:
        signals["target_p"] = 0.5 * (logs["p_WM"][:, :3] + logs["p_WM"][:, 3:])
    q_true = logs.get("q_true", logs.get("q"))  # the plant's own q, not the odometry's
    if q_true is not None:
        signals["obstacle_clearance"] = (
            footprint_clearance(q_true, np.array(obstacle.center_xy), obstacle.radius_m, robot)
            if obstacle.enabled
            else np.full(n, np.nan)
        )
    for name, values in logs.items():  # a signal of one entry is saved as a 1-D array
        signals[name] = values[:, 0] if values.shape[1] == 1 else values
    return signals


@dataclass
class RunResult:
    """What :func:`run_scenario` produced."""

    signals: dict[str, np.ndarray]
    metrics: dict
    out_dir: Path | None
    experiment: ExperimentDiagram

    @property
    def skipped_figures(self) -> dict[str, list[str]]:
        """The figures a run with files does not draw: those whose signals its controller
        does not offer, each with the signals it lacks."""
        return missing_signals(self.signals)


def run_scenario(
    scenario: Scenario,
    out_dir: Path | None = None,
    progress: bool = False,
    figures: bool = True,
    replay: bool = True,
    duration_s: float | None = None,
    video_fps: float | None = None,
    extend: Extension | None = None,
) -> RunResult:
    """Builds, simulates and scores a scenario; writes its files to ``out_dir`` if given.

    ``out_dir`` is checked before simulating (:func:`check_out_dir`); the files
    are written into a staging folder next to it, ``metrics.json`` last, that
    replaces ``out_dir`` once complete (:func:`staged_out_dir`): an interrupted
    run leaves no folder that looks complete, a rerun never mixes old and new files.

    With ``video_fps`` (rendered camera only) what the robot saw is also saved,
    as ``camera.mp4`` when imageio-ffmpeg is installed, else ``camera.gif``. ``extend``
    adds systems to the experiment (:func:`~mmvs_drake.experiments.diagram.build_diagram`).
    """
    if out_dir is not None:
        check_out_dir(out_dir)
    experiment = build_diagram(scenario, video_fps=video_fps, extend=extend)
    # Before the whole run, not after it.
    written = out_dir is not None
    offered = list(signal_ports(scenario.controller.cls))
    check_logged_signals(experiment.signal_names, offered, figures and written, replay and written)
    s = experiment.scenario
    duration = s.duration_s if duration_s is None else duration_s
    sim = simulate(experiment, duration, progress=progress)
    signals, wall = sim.signals, sim.wall_time_s
    metrics = run_metrics(signals, s, s.controller.label, duration, wall)
    if out_dir is not None:
        with staged_out_dir(out_dir) as staging:
            _write_run_files(staging, scenario, experiment, sim, figures, replay, video_fps)
            # Written last: a folder with metrics.json is a complete run.
            (staging / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
        out_dir = Path(out_dir)
    return RunResult(signals, metrics, out_dir, experiment)


def _write_run_files(
    out: Path,
    scenario: Scenario,
    experiment: ExperimentDiagram,
    sim: Simulation,
    figures: bool,
    replay: bool,
    video_fps: float | None,
) -> None:
    """The files of a run but ``metrics.json``, into the folder ``out``."""
    np.savez_compressed(out / "signals.npz", **sim.signals)
    (out / "scenario.yaml").write_text(scenario_yaml(scenario))
    if figures:
        from mmvs_drake.experiments.plots import save_all_figures

        placed = experiment.scenario
        save_all_figures(sim.signals, out, placed.robot_model(), scenario=placed.name)
    if replay:
        from mmvs_drake.experiments.replay import write_replay_html

        write_replay_html(sim.signals, experiment.scenario, out / "replay.html")
    if video_fps is not None:
        from mmvs_drake.vision.frame_recorder import save_video

        recorder = experiment.diagram.GetSubsystemByName("frame_recorder")
        frames = recorder.frames(recorder.GetMyContextFromRoot(sim.context))
        save_video(frames, out / "camera.mp4", video_fps)


def check_logged_signals(
    logged: list[str], offered: list[str], figures: bool, replay: bool
) -> None:
    """Refuses, naming the field, a scenario's ``loggers`` that leaves out a signal the
    run's metrics (:data:`~mmvs_drake.experiments.metrics.METRIC_SIGNALS`, and those of
    ``CONTROLLER_METRIC_SIGNALS`` the controller ``offered``; the clearance from
    ``q_true``, or ``q``), its figures or its replay read.

    Raises
    ------
    ValueError
        With the missing signals named.
    """
    needed = [*METRIC_SIGNALS, *(n for n in CONTROLLER_METRIC_SIGNALS if n in offered)]
    if figures:
        needed += [n for names in FIGURE_SIGNALS.values() for n in names if n in offered]
    needed += list(REPLAY_SIGNALS) if replay else []
    missing = list(dict.fromkeys(name for name in needed if name not in logged))
    if "q_true" not in logged and "q" not in logged and "q" not in missing:
        missing.append("q_true")
    if missing:
        raise ValueError(
            f"loggers: this run needs the signals {missing}, which the list leaves out: "
            "add them, or set loggers to null (every signal)"
        )


#: What a run writes; a folder holding only these (or nothing) may be replaced by a new run.
RUN_FILES = ("signals.npz", "metrics.json", "scenario.yaml", "replay.html", "camera.*", "fig*.png")


def _is_run_file(path: Path) -> bool:
    return path.is_file() and any(path.match(pattern) for pattern in RUN_FILES)


def check_out_dir(out_dir: str | Path) -> Path:
    """Makes sure a run can write ``out_dir``, without creating it: a folder that is
    empty or holds a previous run's files only, in a writable parent folder, or a
    missing folder whose nearest existing parent is a writable folder.

    Raises
    ------
    ValueError
        Naming ``out_dir`` and what is wrong with it (a file, not writable,
        a folder with other files).
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: is a file, not a folder")
    cwd, target = Path.cwd().resolve(), out.resolve()
    if cwd == target or target in cwd.parents:
        raise ValueError(
            f"--out {out}: is the current folder or holds it; a run needs a folder of its own"
        )
    if not out.exists():  # created when the run writes it (staged_out_dir)
        existing = next(p for p in target.parents if p.exists())
        if not existing.is_dir():
            raise ValueError(f"--out {out}: cannot create the folder ({existing} is a file)")
        if not os.access(existing, os.W_OK | os.X_OK):
            raise ValueError(f"--out {out}: cannot create the folder ({existing} is not writable)")
        return out
    parent = out.resolve().parent
    if not (os.access(out, os.W_OK | os.X_OK) and os.access(parent, os.W_OK | os.X_OK)):
        raise ValueError(f"--out {out}: the folder or its parent {parent} is not writable")
    others = sorted(p.name for p in out.iterdir() if not _is_run_file(p))
    if others:
        shown = ", ".join(others[:3]) + (", …" if len(others) > 3 else "")
        raise ValueError(
            f"--out {out}: the folder holds files that are not a run's ({shown}); "
            "a run replaces its folder, so choose an empty or new one"
        )
    return out


@contextlib.contextmanager
def staged_out_dir(out_dir: str | Path) -> Iterator[Path]:
    """A staging folder next to ``out_dir`` (``.NAME.partial-…``) that replaces
    ``out_dir`` when the ``with`` block ends normally, and is removed if it raises
    (with the missing parent folders it created)."""
    out = check_out_dir(out_dir).resolve()
    created = [p for p in (out.parent, *out.parent.parents) if not p.exists()]  # deepest first
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValueError(f"--out {out_dir}: cannot create the folder ({err.strerror})") from None
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    try:
        yield staging
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        for folder in created:
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise
    os.chmod(staging, 0o777 & ~_umask())
    old = staging.with_name(staging.name.replace(".partial-", ".old-"))
    if out.exists():
        os.replace(out, old)
    os.replace(staging, out)
    shutil.rmtree(old, ignore_errors=True)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
