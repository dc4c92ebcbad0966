"""``mmvs check --robot NAME``: what would go wrong with a robot, found before a run does.

:func:`check_robot` loads the description and the model (meshes, packages, locked joints,
camera mount, actuators), reads the limits in each joint's units, looks where the camera
points at the home pose and at θd, finds the links in contact at the home pose, checks
the servo gains against their design rule and the payload rating against the arm,
verifies a published model's files against their hashes, builds both plants and runs a
1 s standstill and a short drive on each, and probes whether the acceleration limits let
one channel back-drive another past its no-load speed (:mod:`mmvs_drake.robot.backdrive`).
Every problem names the description's field to fix. The verdict is cached
(:func:`cached_verdict`) for ``mmvs list``.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from mmvs_drake.cache import cache_dir
from mmvs_drake.commands import one_line

#: Length of the standstill (s) and of the drive (s) of the check.
STANDSTILL_S = 1.0
DRIVE_S = 3.0
#: The standstill's allowed drift: platform (m) and joints (m or rad).
STANDSTILL_DRIFT = 5e-3
#: The drive's arm joints must travel at least this fraction of what their references
#: ask (a joint jammed by contact or an overload moves much less).
DRIVE_TRAVEL_FRACTION = 0.7
#: An explicit velocity loop kp·h/m above this is refused (docs/paper.md#servo-design).
SERVO_STEP_RATIO = 0.5


@dataclass
class Finding:
    """One line of the report: ``level`` is ``error`` (the robot is not ready), ``warning``
    or ``ok``; ``field`` the description's field to fix (or the step)."""

    level: str
    field: str
    message: str

    def line(self) -> str:
        mark = {"error": "✗", "warning": "!", "ok": "✓"}[self.level]
        return f"  {mark} {self.field}: {self.message}"


@dataclass
class CheckReport:
    """The findings of :func:`check_robot`, in the order found."""

    robot: str
    findings: list[Finding] = field(default_factory=list)

    @property
    def ready(self) -> bool:
        return not any(f.level == "error" for f in self.findings)

    def add(self, level: str, field_name: str, message: str) -> None:
        self.findings.append(Finding(level, field_name, message))

    def text(self) -> str:
        lines = [f"mmvs check --robot {self.robot}"]
        lines += [f.line() for f in self.findings]
        errors = sum(f.level == "error" for f in self.findings)
        lines.append("ready" if self.ready else f"not ready: {errors} problem(s) to fix")
        return "\n".join(lines)


def check_robot(name: str, drive: bool = True) -> CheckReport:
    """Check the robot ``name`` (a shipped robot's name or a description's path).

    ``drive`` runs the standstill and the drive on both plants (seconds; without it only
    the static checks). Returns the report; caches the verdict of a full check.
    """
    from mmvs_drake.robot.description import load_robot

    report = CheckReport(robot=name)
    try:
        robot = load_robot(name)
    except (ValueError, FileNotFoundError) as err:
        report.add("error", "description", one_line(err))
        return report
    report.robot = robot.name
    report.add("ok", "description", f"{robot.path} ({robot!r})")
    if not _check_vendor_files(robot, report):
        return report
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ok = _check_model(robot, report) and _check_kinematics(robot, report)
        if ok:
            _check_servos(robot, report)
            _check_payload(robot, report)
            if drive:
                _check_plants(robot, report)
    for warning in caught:
        report.add("warning", "run", one_line(warning.message))
    if drive:
        _store_verdict(robot, report)
    return report


def _check_vendor_files(robot, report: CheckReport) -> bool:
    from mmvs_drake.robot import package
    from mmvs_drake.robot.model_file import sha256_of

    expected = robot.description.vendor_files_sha256
    if not expected:
        return True
    bad = []
    for relative, digest in expected.items():
        path = package.MODELS_DIR / relative
        if not path.is_file():
            bad.append(f"{relative} (missing)")
        elif sha256_of(path) != digest:
            bad.append(f"{relative} (changed)")
    if bad:
        report.add(
            "error",
            "vendor_files_sha256",
            f"the vendor's files must be byte-identical to upstream: {', '.join(bad)}",
        )
        return False
    report.add("ok", "vendor_files_sha256", f"{len(expected)} vendor files match their hashes")
    return True


def _check_model(robot, report: CheckReport) -> bool:
    from mmvs_drake.robot.limits import robot_limits
    from mmvs_drake.robot.models import self_contacts

    try:
        limits = robot_limits(robot)
    except (ValueError, FileNotFoundError, RuntimeError) as err:
        report.add("error", "model", one_line(err))
        return False
    joints = []
    for k, name in enumerate(robot.arm_joints):
        unit, effort_unit = limits.joint_position_units[k], limits.joint_effort_units[k]
        lo, hi = limits.joint_lower_rad[k], limits.joint_upper_rad[k]
        span = "continuous" if not np.isfinite(lo) else f"[{lo:g}, {hi:g}] {unit}"
        speed = limits.velocity[robot.num_platform_v + k]
        joints.append(
            f"{name} {limits.joint_types[k]} {span}, {speed:g} {unit}/s, "
            f"{limits.joint_effort_Nm[k]:g} {effort_unit}"
        )
    report.add("ok", "arm_joints", "; ".join(joints))
    touching = self_contacts(robot)
    if touching:
        level = "ok" if robot.description.self_collision_filter == "all_pairs" else "error"
        report.add(
            level,
            "self_collision_filter",
            f"links touching at the home pose: {'; '.join(touching)}"
            + (" (filtered: all_pairs)" if level == "ok" else ""),
        )
    else:
        report.add("ok", "self_collision_filter", "no links touch at the home pose")
    return True


def _check_kinematics(robot, report: CheckReport) -> bool:
    import yaml

    from mmvs_drake.robot.kinematics import (
        RobotKinematics,
        look_direction,
        looks_at_workspace,
        optimal_arm_angles,
    )

    kinematics = RobotKinematics(robot)
    layer = yaml.safe_load(robot.scenario_layer or "{}") or {}
    given = (layer.get("controller") or {}).get("kinematic", {}).get("theta_d")
    theta_d = np.asarray(
        given if given is not None else optimal_arm_angles(robot, 0.0, kinematics), dtype=float
    )
    ok = True
    for field_name, theta in (
        ("home_arm_angles", np.asarray(robot.description.home_arm_angles, dtype=float)),
        ("scenario.controller.kinematic.theta_d", theta_d),
    ):
        X_WC = kinematics.X_WC(np.concatenate([[0.0, 0.0, 0.0], theta]))
        elevation, heading = np.degrees(look_direction(X_WC.rotation().matrix()))
        where = (
            f"the camera at {np.array2string(X_WC.translation(), precision=3)} m looks "
            f"{elevation:+.1f}° above the horizontal, {heading:+.1f}° off the platform's +x"
        )
        if looks_at_workspace(X_WC.rotation().matrix()) and X_WC.translation()[2] > 0.1:
            report.add("ok", field_name, where)
        else:
            ok = False
            report.add(
                "error",
                field_name,
                f"{where}: it must look at the workspace (within 45° of the horizontal and "
                "of the platform's forward axis, above the floor)",
            )
    return ok


def _check_servos(robot, report: CheckReport) -> None:
    """kp > 0 (the parameters' validation) and the explicit loops' kp·h/m at home."""
    from pydrake.geometry import SceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from mmvs_drake.robot.multibody_plant import add_multibody_robot
    from mmvs_drake.robot.plant_params import pi_servo_gains
    from mmvs_drake.robot.plants import robot_plant_params

    params = robot_plant_params(robot, "multibody")
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    robot_plant = add_multibody_robot(builder, scene_graph, params, robot)
    plant = robot_plant.plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, robot.home_q())
    mass = np.diag(plant.CalcMassMatrix(context))
    p = robot.num_platform_v
    inertia = np.concatenate([[mass[0]], [mass[2]] if p == 2 else mass[1:3], mass[3:]])
    kp = params.servo.kp()
    ratio = kp * params.time_step_s / inertia
    worst = int(np.argmax(ratio))
    name = "kp_platform" if worst < p else "kp_joints"
    index = worst if worst < p else worst - p
    if ratio[worst] > SERVO_STEP_RATIO:
        kp_rule, _, _ = pi_servo_gains(float(inertia[worst]), 0.0, 0.25 / params.time_step_s)
        report.add(
            "error",
            f"plants.multibody.servo.{name}[{index}]",
            f"kp·h/m = {ratio[worst]:.2f} > {SERVO_STEP_RATIO} at the home pose (m = "
            f"{inertia[worst]:.4g}): the explicit loop would ring; lower it (the rule at "
            f"a = 1/(4h) gives {kp_rule:.4g})",
        )
    else:
        report.add(
            "ok",
            "plants.multibody.servo",
            f"largest kp·h/m {ratio[worst]:.3f} ({robot.velocity_names[worst]}) at the home pose",
        )


def _check_payload(robot, report: CheckReport) -> None:
    from mmvs_drake.robot.limits import arm_payload_capacity_kg

    body = robot.description.camera_body
    capacity, joint = arm_payload_capacity_kg(robot)
    rating = robot.description.payload_rating_kg[body]
    message = (
        f"{rating:g} kg; the arm holds {capacity:.3g} kg at its worst pose with a margin "
        f"of 2 ({joint} limits)"
    )
    report.add("ok" if rating <= capacity else "warning", f"payload_rating_kg.{body}", message)


def _check_plants(robot, report: CheckReport) -> None:
    from mmvs_drake.robot.drive import run_drive
    from mmvs_drake.robot.plants import make_robot_diagram, robot_plant_params

    for plant in ("multibody", "reduced"):
        try:
            drift = _standstill(robot, plant, make_robot_diagram, robot_plant_params)
        except (ValueError, RuntimeError) as err:
            report.add(
                "error", f"plants.{plant}", f"the plant does not build or run: {one_line(err)}"
            )
            continue
        field_name = f"plants.{plant}"
        if drift > STANDSTILL_DRIFT:
            report.add(
                "error",
                field_name,
                f"{STANDSTILL_S:g} s standstill: the robot drifted {drift:.3g} (m or rad) "
                "with v_ref = 0 (the servos do not hold it: check the gains and the masses)",
            )
        else:
            report.add("ok", field_name, f"{STANDSTILL_S:g} s standstill, drift {drift:.2g}")
        result = run_drive(robot, plant, DRIVE_S, log_period_s=0.01)
        if _judge_drive(robot, plant, result, report) and plant == "multibody":
            _check_backdrive(robot, report)  # a plant that drives


#: A held channel slower than this fraction of its limit when the swings start is named:
#: its drive cannot hold the limit there (the envelope leaves 1 − 1/no_load of its stall
#: effort at the limit), so its probes test it at that speed.
HELD_FRACTION = 0.98


def _check_backdrive(robot, report: CheckReport) -> None:
    """The back-drive probes (:mod:`mmvs_drake.robot.backdrive`) on the multibody plant:
    no channel held at its limit goes past its no-load speed, alone (an error on the
    servo's field) or while another channel reverses (an error on that channel's
    ``acceleration_limits`` entry, with a measured value that passes). All the others
    reversing at once, in phase, is a stress beyond that rule: past the no-load speed it
    is a warning, as are the holds not probed and those the drive cannot keep."""
    from mmvs_drake.robot import backdrive
    from mmvs_drake.robot.drive import channel_units

    prober = backdrive.Prober(robot)
    made, skipped = backdrive.probes(robot)
    results = prober.run(made)
    units = channel_units(robot)
    for s in skipped:
        unit, side = units[s.held], "+" if s.sign > 0 else "−"
        report.add(
            "warning",
            "backdrive",
            f"{backdrive.channel_label(robot, s.held)} not held at {side}its limit: its "
            f"longest probe travels {s.travel:.2f} {unit}, its range leaves "
            f"{max(s.room, 0.0):.2f} {unit} clear of the position clamp",
        )
    for r in results:
        if not r.probe.swung and r.held_ratio < HELD_FRACTION:
            h, side = r.probe.held, "+" if r.probe.sign > 0 else "−"
            report.add(
                "warning",
                "backdrive",
                f"{backdrive.channel_label(robot, h)} cannot keep {side}its limit: "
                f"{r.held_ratio:.2f} × it when the swings start (its drive's effort at the "
                "limit does not carry the load); its probes test it there",
            )
    _report_failures(robot, prober, results, report)
    paired = [r for r in results if len(r.probe.swung) <= 1]
    together = [r for r in results if len(r.probe.swung) > 1]
    if paired and all(r.passed for r in paired):
        closest = max(paired, key=lambda r: r.peak_ratio / r.no_load_ratio)
        most = max((r.peak_ratio for r in together), default=float("nan"))
        report.add(
            "ok",
            "acceleration_limits",
            f"{len(paired)} back-drive probes (alone, or one other channel reversing) within "
            f"the no-load speeds; the closest: {backdrive.describe(robot, closest)}; "
            f"all at once, at most {most:.3f} ×",
        )


def _report_failures(robot, prober, results, report: CheckReport) -> None:
    """The errors and warnings of the probes past their no-load speeds: a baseline's on the
    servo; one error per ``acceleration_limits`` entry (its worst probe, the smallest
    passing value measured); a warning per all-at-once probe, with each channel's push.
    A probe whose baseline already failed adds nothing to its baseline's error."""
    from mmvs_drake.robot import backdrive
    from mmvs_drake.robot.drive import channel_units

    units = channel_units(robot)
    failed = [r for r in results if not r.passed]
    base_failed = {(r.probe.held, r.probe.sign) for r in failed if not r.probe.swung}
    by_entry: dict[int, list] = {}
    for r in failed:
        hold, line = (r.probe.held, r.probe.sign), backdrive.describe(robot, r)
        if not r.probe.swung:
            report.add(
                "error",
                "plants.multibody.servo",
                f"{line}: its servo lets it past its no-load speed by itself (gravity, or "
                "gains too soft for the load): stiffen that servo's gains",
            )
        elif hold in base_failed:
            continue
        elif len(r.probe.swung) == 1:
            by_entry.setdefault(r.probe.swung[0], []).append(r)
        else:
            pushes = sorted(
                (
                    (o.peak_ratio - o.baseline_ratio, o.probe.swung[0])
                    for o in results
                    if len(o.probe.swung) == 1 and (o.probe.held, o.probe.sign) == hold
                ),
                reverse=True,
            )[:3]
            shown = ", ".join(f"{backdrive.channel_label(robot, c)} +{d:.3f}" for d, c in pushes)
            report.add(
                "warning",
                "backdrive",
                f"{line}: past its no-load speed; each alone pushes it by {shown}",
            )
    for c, entry in by_entry.items():
        worst = max(entry, key=lambda r: r.peak_ratio)
        values = [prober.passing_limit(r) for r in entry]
        value = None if None in values else min(values)
        fix = (
            f"at {value:g} {units[c]}/s² this probe passes (measured)"
            if value is not None
            else "no value down to a fifth of it passes: stiffen the held channel's servo"
        )
        report.add(
            "error",
            f"acceleration_limits[{c}]",
            f"{backdrive.describe(robot, worst)}: past its no-load speed; {fix}",
        )


def _standstill(robot, plant: str, make_robot_diagram, robot_plant_params) -> float:
    from pydrake.systems.analysis import Simulator

    from mmvs_drake.robot.models import add_floor

    diagram, ports = make_robot_diagram(robot, robot_plant_params(robot, plant), add_floor)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    ports.v_ref.FixValue(context, np.zeros(robot.num_v))
    q0 = robot.home_q()
    ports.set_initial_state(context, q0, np.zeros(robot.num_v))
    simulator.AdvanceTo(STANDSTILL_S)
    q = ports.q.Eval(context)
    return float(np.max(np.abs(q - q0)))


def _judge_drive(robot, plant: str, result: dict, report: CheckReport) -> bool:
    """Reports the drive (an error if a joint jammed or the state is not finite); True if
    it passed."""
    from mmvs_drake.robot.limits import robot_limits

    t, q, v_ref = result["t"], result["q"], result["v_ref"]
    p = robot.num_platform_v
    units = robot_limits(robot).joint_position_units
    rate = np.abs(v_ref[:, p:])
    commanded = np.sum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t)[:, None], axis=0)
    travelled = np.sum(np.abs(np.diff(q[:, 3:], axis=0)), axis=0)
    short = [
        f"{name} moved {travelled[k]:.3g} {units[k]} of {commanded[k]:.3g} {units[k]} asked"
        for k, name in enumerate(robot.arm_joints)
        if commanded[k] > 1e-6 and travelled[k] < DRIVE_TRAVEL_FRACTION * commanded[k]
    ]
    distance = float(np.sum(np.hypot(np.diff(q[:, 0]), np.diff(q[:, 1]))))
    if short or not np.all(np.isfinite(q)):
        report.add(
            "error",
            f"plants.{plant}",
            f"{DRIVE_S:g} s drive: {'; '.join(short) or 'the state is not finite'} (a joint "
            "jammed by contact between the robot's links, a limit or an overload: "
            "self_collision_filter, the servo gains, the effort limits)",
        )
        return False
    report.add(
        "ok",
        f"plants.{plant}",
        f"{DRIVE_S:g} s drive: {distance:.2f} m driven, every arm joint followed its references",
    )
    return True


# --------------------------------------------------------------------------------------
# The cached verdict (mmvs list)
# --------------------------------------------------------------------------------------


def _fingerprint(robot) -> str:
    """SHA-256 of the description's and the model file's bytes and the toolkit's version."""
    import hashlib
    from importlib.metadata import PackageNotFoundError, version

    try:
        toolkit = version("mmvs_drake")
    except PackageNotFoundError:
        toolkit = "source"
    digest = hashlib.sha256(toolkit.encode())
    for path in (Path(robot.path), robot.model_file):
        if path.is_file():
            digest.update(path.read_bytes())
    return digest.hexdigest()


def _verdict_path(name: str) -> Path:
    return cache_dir("check") / f"{name}.json"


def _store_verdict(robot, report: CheckReport) -> None:
    path = _verdict_path(robot.name)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        errors = [asdict(f) for f in report.findings if f.level == "error"]
        path.write_text(
            json.dumps(
                {"fingerprint": _fingerprint(robot), "ready": report.ready, "errors": errors}
            )
        )
    except OSError:
        pass  # a read-only cache: mmvs list then shows the quick check only


def cached_verdict(robot) -> dict | None:
    """The last full check's verdict of ``robot`` (``{"ready": bool, "errors": [...]}``) if
    its description and model file have not changed since, else None."""
    path = _verdict_path(robot.name)
    try:
        verdict = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return verdict if verdict.get("fingerprint") == _fingerprint(robot) else None


def quick_problem(name: str) -> str:
    """What ``mmvs list`` shows of a robot: "" if its last full check passed (or, never
    checked, its description loads), else the first problem."""
    from mmvs_drake.robot.description import load_robot

    try:
        robot = load_robot(name)
    except (ValueError, FileNotFoundError) as err:
        return one_line(err)
    if not robot.model_file.is_file():
        return f"model: no such file {robot.model_file}"
    verdict = cached_verdict(robot)
    if verdict is not None and not verdict["ready"]:
        first = verdict["errors"][0] if verdict["errors"] else {"field": "?", "message": ""}
        return f"{first['field']}: {first['message']}"
    return ""
