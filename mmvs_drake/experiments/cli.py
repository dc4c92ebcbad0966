"""The ``mmvs`` command: run scenarios, draw their diagrams, compare controllers.

::

    mmvs run SCENARIO [--out DIR] [--plant multibody|reduced] [--robot NAME]
                      [--camera geometric|rendered] [--controller NAME]
                      [--duration S] [--seed N] [--set KEY=VALUE ...]
    mmvs diagram SCENARIO --out FILE.svg
    mmvs compare SCENARIO [--controllers A,B,...] [--out DIR] [--set KEY=VALUE ...]
    mmvs list
    mmvs check --robot NAME [--static]
    mmvs identify [--duration S] [--seed N] [--out FILE.yaml] ...
    mmvs bench [targets|plants|vision_geometric|vision_rendered|experiments|loop_python|noise|all
                [OPTIONS ...]]
    mmvs faults [SCENARIO] [--only NAME ...] [--out DIR]
    mmvs sweep SCENARIO --runs N --vary KEY=DIST ... --out DIR [--controllers A,B,...]
               [--scheduler ADDRESS] [--seed S] [--save-signals]
    mmvs report DIR
    mmvs station SCENARIO [--listen ENDPOINT] [--realtime-factor R] [--record FILE.mcap]
    mmvs control SCENARIO [--controller NAME] [--connect ENDPOINT]
    mmvs replay FILE.mcap [--controller NAME] [--out FILE.mcap]

SCENARIO is a shipped scenario's name (``experiment1``) or a YAML path (several are
layered); ``--set`` overrides any field by its dotted path (``--set target.speed_mps=0.3``);
``--controller`` takes a shipped controller (``mmvs list``), ``NAME+VARIANT``
(``paper+fixed``), a plugin's name or ``module:attribute`` (docs/controllers.md).
The CLI is the top floor: :class:`~mmvs_drake.experiments.run.RunSpec` is the run's API.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mmvs_drake.bridge.command import add_bridge_parsers, add_record_argument, run_recording
from mmvs_drake.campaigns.command import add_campaign_parsers
from mmvs_drake.commands import run_command
from mmvs_drake.experiments.faults import add_faults_parser
from mmvs_drake.experiments.run import add_run_arguments, spec_from_args


def _load(args):
    return spec_from_args(args).load()


def _default_out(args, suffix: str = "") -> Path:
    name = Path(args.scenario[-1]).stem
    return Path(args.out) if args.out else Path("results") / f"{name}{suffix}"


#: The printed metrics that exist only when their signals are logged (the controller's
#: own, the true features).
_CONTROLLER_METRICS = (
    "chi_hat_rel_change_last5s",
    "rms_velocity_tracking_error",
    "true_final_max_abs_feature_error_px",
    "true_rms_feature_error_px",
)


def _print_metrics(metrics: dict) -> None:
    keys = (
        "true_final_max_abs_feature_error_px",
        "final_max_abs_feature_error_px",
        "true_rms_feature_error_px",
        "rms_feature_error_px",
        "min_obstacle_clearance_m",
        "max_abs_v_ref",
        "within_velocity_limits",
        "chi_hat_rel_change_last5s",
        "rms_velocity_tracking_error",
        "realtime_factor",
    )
    for key in keys:
        if metrics.get(key) is None and key in _CONTROLLER_METRICS:
            continue  # a metric of a signal the controller does not offer
        value = metrics.get(key)
        if isinstance(value, float):
            value = f"{value:.4g}"
        elif isinstance(value, list):
            value = "[" + ", ".join(f"{v:.3g}" for v in value) + "]"
        if key == "final_max_abs_feature_error_px":
            seen, samples = metrics["final_window_seen_samples"], metrics["final_window_samples"]
            if seen == 0:
                value = f"no valid sample in the last 2 s ({samples} samples)"
            elif seen < samples:
                value = f"{value} (over the {seen} of {samples} samples seen in the last 2 s)"
        print(f"  {key:34s} {value}")
    print(f"  {'chatter of u (v_c, v_ref, v)':34s} {_chatter_text(metrics)}")


def _chatter_text(metrics: dict) -> str:
    """The forward channel's chatter (docs/paper.md#chatter-metric) of v_c (when offered),
    v_ref and v, and how much of the run v_ref's rate sat at its acceleration limit."""
    values = [metrics.get(k) for k in ("chatter_v_c", "chatter_v_ref", "chatter_v")]
    text = ", ".join("—" if v is None or v[0] is None else f"{v[0]:.3g}" for v in values)
    fraction = (metrics.get("v_ref_rate_at_limit_fraction") or [0.0])[0]
    return f"{text} m/s; v_ref[u] at its acceleration limit {100 * fraction:.1f} % of the run"


def _warn_if_target_out_of_view(scenario) -> None:
    """``mmvs: warning: marker k of the target is not in view at t = 0 (…)`` on stderr."""
    from mmvs_drake.robot.kinematics import RobotKinematics
    from mmvs_drake.scenarios.scenario import place_target
    from mmvs_drake.scenarios.view import initial_view_problems

    kinematics = RobotKinematics(scenario.robot_model())
    for problem in initial_view_problems(place_target(scenario, kinematics), kinematics):
        print(f"mmvs: warning: {problem}", file=sys.stderr)


def _warn_if_unbased(names: list[str]) -> None:
    """``mmvs: warning: FILE names no base: …`` on stderr (:func:`unbased_file`)."""
    from mmvs_drake.scenarios.scenario import unbased_file

    path = unbased_file(names)
    if path is not None:
        print(
            f"mmvs: warning: {path} names no base: it is laid over the built-in defaults "
            "alone (no obstacle, seed 0); start it with `base: experiment2` (or another "
            "scenario of `mmvs list`) to change only what it gives",
            file=sys.stderr,
        )


def cmd_run(args) -> int:
    from mmvs_drake.experiments.run import check_out_dir, run_scenario

    scenario = _load(args)
    _warn_if_unbased(args.scenario)
    out = check_out_dir(_default_out(args))
    _warn_if_target_out_of_view(scenario)
    camera = "rendered" if scenario.camera.rendered else "geometric"
    print(
        f"mmvs run {scenario.name}: robot={scenario.robot.name} "
        f"plant={scenario.robot.plant_name} camera={camera} "
        f"controller={scenario.controller.label} duration={scenario.duration_s} s "
        f"seed={scenario.seed}"
    )
    with run_recording(args, scenario) as extend:
        result = run_scenario(
            scenario, out, progress=True, video_fps=args.video_fps, extend=extend
        )
    _print_metrics(result.metrics)
    print(f"  wrote {out}/ ({', '.join(_written_files(out))})")
    for name, signals in result.skipped_figures.items():
        print(f"  skipped {name}: {scenario.controller.name} offers no {', '.join(signals)}")
    return 0


def _written_files(out: Path) -> list[str]:
    """The files of a run in ``out``, in :data:`RUN_FILES`'s order (figures as fig*.png)."""
    from mmvs_drake.experiments.run import RUN_FILES

    names = sorted(p.name for p in out.iterdir() if p.is_file())
    written = []
    for pattern in RUN_FILES:
        matches = [name for name in names if Path(name).match(pattern)]
        written += [pattern] if len(matches) > 1 else matches
    return written


def cmd_diagram(args) -> int:
    from mmvs_drake.experiments import graphviz
    from mmvs_drake.experiments.diagram import build_diagram

    diagram = build_diagram(_load(args)).diagram
    # The loop of Fig. 3 (the README's picture), the two subsystems' interface, their insides.
    for path in graphviz.write_diagram_svgs(diagram, Path(args.out)):
        print(f"wrote {path}")
    return 0


def cmd_compare(args) -> int:
    from mmvs_drake.experiments.compare import compare_controllers

    spec = spec_from_args(args)
    scenario = spec.load()
    out = _default_out(args, "_compare")
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: is a file, not a folder")
    _warn_if_target_out_of_view(scenario)
    _, text = compare_controllers(spec, out, progress=True, choices=args.controllers)
    print(text)
    print(f"wrote {out}/comparison.json and {out}/comparison.md")
    return 0


def _robot_line(name: str) -> str:
    """One robot of ``mmvs list``, marked NOT READY when its description does not load or
    its last ``mmvs check`` failed (mmvs_drake.robot.check.quick_problem)."""
    from mmvs_drake.robot.check import quick_problem
    from mmvs_drake.robot.description import DEFAULT_ROBOT, load_robot

    problem = quick_problem(name)
    mark = f"; NOT READY: {problem} (mmvs check --robot {name})" if problem else ""
    try:
        robot = load_robot(name)
    except (ValueError, FileNotFoundError):
        return f"{name} (--robot {name}){mark}"
    default = ", the default" if name == DEFAULT_ROBOT else ""
    return (
        f"{name} (--robot {name}{default}): {robot.description.description}; "
        f"{robot.kind}, {robot.num_arm_joints} arm joints, v of {robot.num_v} entries{mark}"
    )


def cmd_list(args) -> int:
    from mmvs_drake.control.registry import ALIASES, available_controllers
    from mmvs_drake.robot.description import available_robots
    from mmvs_drake.scenarios.scenario import available_scenarios
    from mmvs_drake.vision.camera_config import CAMERA_MODELS

    rows = {
        "scenarios": available_scenarios(),
        "robots": [_robot_line(name) for name in available_robots()],
        "controllers": [
            *(f"{n} (--controller {n}): {text}" for n, text in available_controllers()),
            *(f"{a} (--controller {a}): {name}" for a, name in ALIASES.items()),
            "MODULE:ATTRIBUTE (--controller my_module:MyController): a controller of your "
            "own (docs/controllers.md)",
        ],
        "cameras": [f"{kind} (--camera {kind})" for kind in CAMERA_MODELS],
    }
    for title, names in rows.items():
        print(f"{title}:")
        for name in names:
            print(f"  {name}")
    return 0


def cmd_check(args) -> int:
    from mmvs_drake.robot.check import check_robot

    report = check_robot(args.robot, drive=not args.static)
    print(report.text())
    return 0 if report.ready else 1


def cmd_identify(args) -> int:
    from mmvs_drake.robot.identification import identify_from_args

    return identify_from_args(args)


def cmd_bench(args) -> int:
    from mmvs_drake.benchmarks.suite import run_benchmarks

    return run_benchmarks(args.benchmark, args.options)


def _add_check_parser(sub) -> None:
    check = sub.add_parser(
        "check",
        help="find what would go wrong with a robot (model, limits, camera, plants)",
        description=(
            "Load the robot's description and model, check its joints, camera, servos, "
            "payload and self-collisions, build both plants and run a 1 s standstill and "
            "a 3 s drive on each; every problem names the field to fix. Ends with 'ready'."
        ),
    )
    check.add_argument(
        "--robot", required=True, metavar="NAME", help="a robot's name or description path"
    )
    check.add_argument("--static", action="store_true", help="skip the plants' runs")
    check.set_defaults(func=cmd_check)


def _add_identify_parser(sub) -> None:
    from mmvs_drake.robot.identification.command import DESCRIPTION, add_arguments

    identify = sub.add_parser(
        "identify",
        help="identify χ of the multibody robot and write the χ file",
        description=DESCRIPTION,
    )
    add_arguments(identify)
    identify.set_defaults(func=cmd_identify)


BENCHMARK_NAMES = (
    "targets",
    "plants",
    "vision_geometric",
    "vision_rendered",
    "experiments",
    "loop_python",
    "flips",
    "floor",
    "noise",
    "all",
)


def _add_bench_parser(sub) -> None:
    bench = sub.add_parser(
        "bench",
        help="print the speed and memory figures beside their targets (or one benchmark)",
        description=(
            "Print every figure that has a target beside it (the default, 'targets'), "
            "or run one benchmark by name with its options ('all': each in turn)."
        ),
    )
    bench.add_argument(
        "benchmark",
        nargs="?",
        choices=BENCHMARK_NAMES,
        help="the benchmark to run (default: targets)",
    )
    bench.add_argument(
        "options",
        nargs=argparse.REMAINDER,
        help="options passed to the benchmark (see: mmvs bench NAME --help)",
    )
    bench.set_defaults(func=cmd_bench)


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mmvs", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="simulate a scenario and write its results")
    add_run_arguments(run)
    run.add_argument("--out", metavar="DIR", help="output folder (default results/SCENARIO)")
    run.add_argument(
        "--video-fps",
        type=float,
        metavar="FPS",
        help="with --camera rendered: save what the robot saw (camera.mp4 or camera.gif)",
    )
    add_record_argument(run)
    run.set_defaults(func=cmd_run)

    diagram = sub.add_parser("diagram", help="draw the scenario's diagram as SVG")
    add_run_arguments(diagram, with_options=False)
    diagram.add_argument(
        "--out",
        required=True,
        metavar="FILE.svg",
        help="the loop of the paper's Fig. 3; also writes FILE_root.svg (the subsystems and "
        "their exported ports) and FILE_<subsystem>.svg (each one's blocks)",
    )
    diagram.set_defaults(func=cmd_diagram)

    compare = sub.add_parser(
        "compare", help="run the controller's variants (or --controllers), tabulate metrics"
    )
    add_run_arguments(compare)
    compare.add_argument(
        "--controllers",
        type=lambda text: [name.strip() for name in text.split(",") if name.strip()],
        metavar="A,B,...",
        help="the controllers to compare (default: the variants of the scenario's)",
    )
    compare.add_argument(
        "--out", metavar="DIR", help="output folder (default results/SCENARIO_compare)"
    )
    compare.set_defaults(func=cmd_compare)

    lst = sub.add_parser("list", help="list the scenarios, robots, controllers and cameras")
    lst.set_defaults(func=cmd_list)

    _add_check_parser(sub)
    _add_identify_parser(sub)
    _add_bench_parser(sub)
    add_faults_parser(sub)
    add_campaign_parsers(sub)
    add_bridge_parsers(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Runs the command of ``argv`` (:func:`mmvs_drake.commands.run_command`: bad input is
    one line on stderr, ``mmvs: error: …``, exit status 2; a Drake ``RuntimeError`` 1;
    Ctrl-C 130; ``MMVS_TRACEBACK=1`` shows the traceback instead)."""
    return run_command(make_parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
