"""The bridge's commands: ``mmvs station``, ``mmvs control``, ``mmvs replay``, and
``mmvs run``'s ``--record``.

::

    mmvs station SCENARIO [--listen tcp/127.0.0.1:7448] [--realtime-factor R] [--wait S]
                 [--command-timeout FRAMES] [--state-rate HZ] [--record FILE.mcap]
                 [--out DIR] [run options]
    mmvs control SCENARIO [--controller NAME] [--connect tcp/127.0.0.1:7448]
                 [--stale-frames N] [--wait S] [--out DIR] [--link-delay S] [--link-drop P]
    mmvs replay FILE.mcap [--scenario NAME ...] [--controller NAME] [--out FILE.mcap]
    mmvs run SCENARIO ... --record FILE.mcap

Endpoints are on loopback unless ``--remote`` is given, and then TLS (``tls/HOST:PORT``
with ``--tls-ca-file``, ``--tls-cert``, ``--tls-key``). docs/bridge.md is the guide.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path

from mmvs_drake.bridge import DEFAULT_ENDPOINT
from mmvs_drake.commands import run_command


def add_link_arguments(p: argparse.ArgumentParser, listens: bool) -> None:
    """The endpoints, TLS files, ROS 2 domain and topic remaps of a node."""
    default = "listens on" if listens else "connects to"
    p.add_argument(
        "--listen", action="append", metavar="ENDPOINT",
        help=f"listen on tcp/HOST:PORT (the station {default} {DEFAULT_ENDPOINT} by default)",
    )  # fmt: skip
    p.add_argument("--connect", action="append", metavar="ENDPOINT", help="connect to ENDPOINT")
    p.add_argument(
        "--remote", action="store_true",
        help="allow an endpoint off this machine (it must be tls/HOST:PORT)",
    )  # fmt: skip
    p.add_argument("--tls-ca-file", metavar="PEM", help="the CA of the peers' certificates")
    p.add_argument("--tls-cert", metavar="PEM", help="this node's certificate (mutual TLS)")
    p.add_argument("--tls-key", metavar="PEM", help="this node's private key")
    p.add_argument("--domain-id", type=int, default=0, metavar="N", help="ROS 2 domain (0)")
    add_remap_argument(p)


def add_remap_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--remap", action="append", metavar="FROM=TO",
        help="a topic's name on the link (/cmd_vel=/base/cmd_vel); see docs/bridge.md",
    )  # fmt: skip


def link_settings(args, listens: bool):
    """The :class:`~mmvs_drake.bridge.transport.LinkSettings` of
    :func:`add_link_arguments`' arguments."""
    from mmvs_drake.bridge.transport import LinkSettings

    listen, connect = list(args.listen or []), list(args.connect or [])
    if not listen and not connect:
        (listen if listens else connect).append(DEFAULT_ENDPOINT)
    for flag in ("tls_ca_file", "tls_cert", "tls_key"):
        path = getattr(args, flag)
        if path is not None and not Path(path).is_file():
            raise ValueError(f"--{flag.replace('_', '-')} {path}: no such file")
    return LinkSettings(
        tuple(listen), tuple(connect), args.remote, args.tls_ca_file, args.tls_cert, args.tls_key
    )


def open_link(args, listens: bool, wait_s: float = 0.0, faults=None):
    """The node's link (a :class:`~mmvs_drake.bridge.transport.Link`, behind a
    :class:`~mmvs_drake.bridge.transport.FaultyLink` when ``faults`` are active)."""
    from mmvs_drake.bridge.topics import topic_names
    from mmvs_drake.bridge.transport import FaultyLink, Link

    if args.domain_id < 0:
        raise ValueError(f"--domain-id must be >= 0, got {args.domain_id}")
    link = Link(link_settings(args, listens), topic_names(args.remap), args.domain_id, wait_s)
    return FaultyLink(link, faults) if faults is not None and faults.active else link


def _header(name: str, scenario, where: str) -> str:
    camera = "rendered" if scenario.camera.rendered else "geometric"
    return (
        f"mmvs {name} {scenario.name}: robot={scenario.robot.name} "
        f"plant={scenario.robot.plant_name} camera={camera} duration={scenario.duration_s} s "
        f"seed={scenario.seed} {where}"
    )


def cmd_station(args) -> int:
    from mmvs_drake.bridge.record import McapRecorder, check_record_path
    from mmvs_drake.bridge.station_node import StationOptions, run_station
    from mmvs_drake.bridge.transport import check_endpoints
    from mmvs_drake.experiments.run import check_out_dir, spec_from_args

    state_rate = args.state_rate if args.state_rate != 0 else None
    options = StationOptions(args.realtime_factor, args.wait, args.command_timeout, state_rate)
    options.validate()
    check_endpoints(link_settings(args, listens=True))
    scenario = spec_from_args(args).load()
    out = check_out_dir(Path(args.out)) if args.out else None
    record = check_record_path(args.record) if args.record else None
    link = open_link(args, listens=True)
    _echo(_header("station", scenario, f"on {', '.join(_endpoints(args, True))}"))
    try:
        with contextlib.ExitStack() as stack:
            recorder = None
            if record is not None:
                recorder = stack.enter_context(
                    McapRecorder(record, link.names, recording_metadata(scenario, "station"))
                )
            result = run_station(scenario, link, options, recorder, out, echo=_echo)
    finally:
        link.close()
    _print_station(result, out, record)
    interrupted = result["metrics"].get("interrupted_at_s")
    if interrupted is not None:
        print(f"mmvs: interrupted (Ctrl-C) at t = {interrupted:.3f} s", file=sys.stderr)
        return 130
    return 0


def _echo(text: str) -> None:
    print(text, flush=True)


def _endpoints(args, listens: bool) -> list[str]:
    return [*link_settings(args, listens).listen, *link_settings(args, listens).connect]


_PRINTED = (
    "final_max_abs_feature_error_px",
    "rms_feature_error_px",
    "min_obstacle_clearance_m",
    "within_velocity_limits",
    "realtime_factor",
)


def _print_station(result: dict, out, record) -> None:
    metrics, link = result["metrics"], result["link"]
    for key in _PRINTED:
        value = metrics.get(key)
        print(f"  {key:34s} {value:.4g}" if isinstance(value, float) else f"  {key:34s} {value}")
    for key in ("camera_to_command", "command_age_on_arrival"):
        s = link[key]
        if s["count"]:
            print(f"  {key:34s} median {s['median_ms']:.2f} ms, p99 {s['p99_ms']:.2f} ms")
    print(f"  {'commands_received':34s} {link['commands_received']}")
    for event in link["watchdog"]:
        rest = event["at_rest_s"]
        at_rest = "not at rest" if rest is None else f"at rest at {rest:.3f} s"
        print(
            f"  watchdog: last command at {event['last_command_s']:.3f} s, zeroed at "
            f"{event['timed_out_s']:.3f} s, {at_rest}"
        )
    if out is not None:
        print(f"  wrote {out}/ (signals.npz, metrics.json, link.json, scenario.yaml)")
    if record is not None:
        print(f"  recorded {record}")


def recording_metadata(scenario, made_by: str) -> dict[str, str]:
    """The MCAP metadata of a recording: the scenario (YAML) and what made it."""
    from mmvs_drake.scenarios.scenario import scenario_yaml

    return {"scenario": scenario_yaml(scenario), "made_by": f"mmvs {made_by}"}


def cmd_control(args) -> int:
    from mmvs_drake.bridge.control_node import ControlOptions, run_control
    from mmvs_drake.bridge.transport import LinkFaults, check_endpoints
    from mmvs_drake.experiments.run import spec_from_args

    check_endpoints(link_settings(args, listens=False))
    scenario = spec_from_args(args).load()
    faults = LinkFaults(args.link_delay, args.link_drop, scenario.seed)
    options = ControlOptions(args.stale_frames, args.wait, args.silence, faults)
    options.validate()
    link = open_link(args, listens=False, wait_s=args.wait, faults=faults)
    _echo(_header("control", scenario, f"to {', '.join(_endpoints(args, False))}"))
    try:
        out = Path(args.out) if args.out else None
        summary = run_control(scenario, link, options, out, echo=_echo)
    finally:
        link.close()
    print(
        f"  ran {summary['controller']} from t = {summary['start_s']:.3f} s to "
        f"{summary['end_s']:.3f} s: {summary['commands_sent']} commands, "
        f"{summary['sensor_stops']} sensor stops, {summary['resumes']} resumes"
    )
    return 0


def cmd_replay(args) -> int:
    from mmvs_drake.bridge.record import check_record_path, read_recording
    from mmvs_drake.bridge.replay import recorded_scenario, replay, write_replay
    from mmvs_drake.bridge.topics import topic_names
    from mmvs_drake.experiments.run import RunSpec

    names = topic_names(args.remap)
    out = check_record_path(args.out, "--out") if args.out else None
    recording = read_recording(args.file, names)
    overrides = list(args.set or [])
    if args.scenario:
        spec = RunSpec(list(args.scenario), overrides, args.robot, args.controller)
        scenario = spec.load()
    else:
        scenario = recorded_scenario(recording, overrides, args.robot, args.controller)
    result = replay(recording, scenario, args.camera_input)
    difference = result.max_abs_difference
    print(
        f"mmvs replay {args.file}: controller={scenario.controller.label} from the "
        f"recorded {result.camera_input}; {result.replayed_t.size} commands replayed, "
        f"{result.recorded_t.size} recorded"
    )
    names_v = scenario.robot_model().velocity_names
    shown = ", ".join(f"{n} {d:.3g}" for n, d in zip(names_v, difference, strict=True))
    print(f"  max |replayed − recorded| {float(max(difference, default=0.0)):.3g} ({shown})")
    if out is not None:
        counts = write_replay(out, recording, result, names)
        print(f"  wrote {out} ({', '.join(f'{k} {v}' for k, v in counts.items())})")
    return 0


def add_record_argument(run: argparse.ArgumentParser) -> None:
    """``mmvs run``'s ``--record FILE.mcap``."""
    run.add_argument(
        "--record", metavar="FILE.mcap",
        help="also record every topic of the bridge (ROS 2 messages) as MCAP (docs/bridge.md)",
    )  # fmt: skip


@contextlib.contextmanager
def run_recording(args, scenario):
    """With ``--record``: the ``extend`` hook of ``run_scenario`` that records the run,
    the file finished when the block ends (dropped if it raises); else None."""
    if not getattr(args, "record", None):
        yield None
        return
    from mmvs_drake.bridge.record import McapRecorder, check_record_path, recording_extension

    path = check_record_path(args.record)
    with McapRecorder(path, metadata=recording_metadata(scenario, "run")) as recorder:
        yield recording_extension(recorder)
    print(f"  recorded {path} ({sum(recorder.counts.values())} messages)")


def _add_station_parser(sub) -> None:
    from mmvs_drake.experiments.run import add_run_arguments

    p = sub.add_parser(
        "station", help="run the simulated station as a process that a controller drives",
        description="The station of mmvs run without its controller: it publishes the "
        "sensors as ROS 2 messages over Zenoh and takes the commands (docs/bridge.md).",
    )  # fmt: skip
    add_run_arguments(p)
    add_link_arguments(p, listens=True)
    p.add_argument(
        "--realtime-factor",
        type=float,
        default=1.0,
        metavar="R",
        help="simulated seconds per wall second (1)",
    )
    p.add_argument(
        "--wait",
        type=float,
        default=30.0,
        metavar="S",
        help="wait this long for a controller before starting (0: start at once)",
    )
    p.add_argument(
        "--command-timeout",
        type=float,
        default=3.0,
        metavar="FRAMES",
        help="the watchdog: zero a command older than this many frames (3)",
    )
    p.add_argument(
        "--state-rate",
        type=float,
        default=100.0,
        metavar="HZ",
        help="rate of /odom and /joint_states (100; 0: every plant step)",
    )
    p.add_argument("--record", metavar="FILE.mcap", help="record what it sends and receives")
    p.add_argument("--out", metavar="DIR", help="write signals.npz, metrics.json, link.json")
    p.set_defaults(func=cmd_station)  # fmt: skip


def _add_control_parser(sub) -> None:
    from mmvs_drake.experiments.run import add_run_arguments

    p = sub.add_parser(
        "control", help="run a controller as a process against the station's topics",
        description="Any controller (--controller) against whatever publishes the "
        "station's topics, on its /clock (docs/bridge.md).",
    )  # fmt: skip
    add_run_arguments(p)
    add_link_arguments(p, listens=False)
    p.add_argument(
        "--stale-frames",
        type=float,
        default=3.0,
        metavar="N",
        help="sensors older than N frames are stale: command zero (3)",
    )
    p.add_argument(
        "--wait", type=float, default=30.0, metavar="S", help="wait this long for the station (30)"
    )
    p.add_argument(
        "--silence",
        type=float,
        default=10.0,
        metavar="S",
        help="give up when the station is silent this long (10)",
    )
    p.add_argument(
        "--link-delay",
        type=float,
        default=0.0,
        metavar="S",
        help="a fault: delay every message both ways by S seconds",
    )
    p.add_argument(
        "--link-drop",
        type=float,
        default=0.0,
        metavar="P",
        help="a fault: drop every message both ways with probability P",
    )
    p.add_argument("--out", metavar="DIR", help="write control.json, control_signals.npz")
    p.set_defaults(func=cmd_control)  # fmt: skip


def _add_replay_parser(sub) -> None:
    p = sub.add_parser(
        "replay", help="feed a recording's camera and odometry into a controller, open loop",
        description="Replays an MCAP recording into a controller and compares its commands "
        "with the recorded ones (docs/bridge.md).",
    )  # fmt: skip
    p.add_argument("file", metavar="FILE.mcap", help="the recording")
    p.add_argument(
        "--scenario",
        nargs="+",
        metavar="NAME",
        help="the scenario (default: the one the recording holds)",
    )
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a field")
    p.add_argument("--robot", metavar="NAME", help="the robot")
    p.add_argument("--controller", metavar="NAME", help="the controller (docs/controllers.md)")
    p.add_argument(
        "--camera-input",
        choices=("images", "features"),
        help="detect the markers in the recorded images, or take the recorded "
        "features (default: images when recorded)",
    )
    p.add_argument(
        "--out",
        metavar="FILE.mcap",
        help="write the recorded and the replayed (/replay/...) commands",
    )
    add_remap_argument(p)
    p.set_defaults(func=cmd_replay)  # fmt: skip


def add_bridge_parsers(sub) -> None:
    """``mmvs station``, ``mmvs control`` and ``mmvs replay``."""
    _add_station_parser(sub)
    _add_control_parser(sub)
    _add_replay_parser(sub)


def main(argv: list[str] | None = None) -> int:
    """``python -m mmvs_drake.bridge station|control|replay …``: the bridge's commands
    without the rest of the CLI's imports (the same arguments, errors and exit statuses
    as ``mmvs``: :func:`mmvs_drake.commands.run_command`)."""
    parser = argparse.ArgumentParser(prog="mmvs", description="the bridge's commands")
    add_bridge_parsers(parser.add_subparsers(dest="command", required=True))
    return run_command(parser.parse_args(argv))
