"""The fault catalogue: each fault at a mild and a severe level, run and judged.

The catalogue is data (``mmvs_drake/scenarios/catalogues/faults.yaml``, a
:class:`FaultCatalogue`): a scenario, the overrides every case shares, and
the cases, each a list of ``--set`` overrides with its level and, for a
severe case, its error bound and why. A case's robot-sized values (the odometry's
lists, a payload by the body's rating, the obstacle) are given as data that
:meth:`FaultCase.overrides_for` sizes for the robot it runs on, so one definition
serves every robot. :func:`run_catalogue` runs every case and :func:`judge` applies
the pass rule to its signals:

- no NaN or Inf in the servos' command (``v_cmd``, after the safety filter) or v;
- |v_cmd| ≤ the robot's limit, |v| ≤ its no-load speed (``no_load_speed_ratio`` × the
  limit: what its motors can reach, docs/paper.md#effort-envelope);
- clearance > 0 (when there is an obstacle);
- χ̂ in its box (``controller.adaptive.chi_min`` … ``chi_max``), for a controller that
  offers ``chi_hat`` and has such a box;
- and either the final **true** error (max |ξ̃| over the last 2 s of the true features,
  ``features_true``) is under the case's bound, or the robot stopped safely: |v| < 0.01
  within 2 s of the controller giving the target up (its ``stopped`` output) or of the
  station's watchdog finding an input stale (``safety_stale``). A case with ``stop_by_s``
  (a stale input) must end in such a stop, at rest from that time on; a case meant to
  test the safety alone (``safety_only``) is judged on the safety rules.

``mmvs faults [SCENARIO]`` writes ``faults.md`` (a valid Markdown table) and
``faults.json``.
"""

# No `from __future__ import annotations`: yaml_load_typed reads field types at run time.
import concurrent.futures
import json
import multiprocessing
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Optional

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed

from mmvs_drake.checks import require_in, require_positive
from mmvs_drake.experiments.markdown import markdown_table
from mmvs_drake.experiments.metrics import feature_error
from mmvs_drake.robot.description import Robot
from mmvs_drake.robot.limits import robot_limits

if TYPE_CHECKING:
    from mmvs_drake.experiments.run import RunSpec

#: The shipped catalogue.
CATALOGUE_FILE = Path(__file__).resolve().parents[1] / "scenarios" / "catalogues" / "faults.yaml"
#: A stopped robot moves slower than this (m/s, rad/s), 2 s after giving the target up.
STOP_SPEED = 0.01
STOP_WITHIN_S = 2.0
LEVELS = ("mild", "severe", "reported")
#: The bodies a case's payload names, by their role (the robot names them).
PAYLOAD_BODIES = ("camera", "platform")


@dataclass
class CasePayload:
    """A payload sized by the body's rating: ``rating_fraction`` × the robot's
    ``payload_rating_kg`` of its camera body or platform body, from ``time_s``."""

    body: str = "camera"
    rating_fraction: float = 0.2
    time_s: float = 0.0

    def validate(self, prefix: str) -> None:
        require_in(f"{prefix}.body", self.body, PAYLOAD_BODIES)
        require_positive(f"{prefix}.rating_fraction", self.rating_fraction)

    def override(self, robot: Robot) -> str:
        d = robot.description
        body = d.camera_body if self.body == "camera" else d.platform_body
        mass = float(f"{self.rating_fraction * robot_limits(robot).payload_rating_kg[body]:.6g}")
        return f"robot_faults.payload={{body: {body}, mass_kg: {mass!r}, time_s: {self.time_s!r}}}"


@dataclass
class CaseOdometry:
    """Odometry faults sized by the robot: ``v_noise_std`` on each of its num_v velocities
    (m/s, rad/s), ``yaw_rate_bias`` on its ω (rad/s)."""

    v_noise_std: float = 0.0
    yaw_rate_bias: float = 0.0

    def override(self, robot: Robot) -> str:
        noise = [self.v_noise_std] * robot.num_v
        bias = [0.0] * robot.num_v
        bias[robot.num_platform_v - 1] = self.yaw_rate_bias
        return f"robot_faults.odometry={{v_bias: {bias}, v_noise_std: {noise}}}"


@dataclass
class FaultCase:
    """One case of the catalogue.

    Attributes
    ----------
    name : short name (a row of the table).
    level : "mild" (judged against the scenario's own bound), "severe" (its own
        ``bound_px``) or "reported" (a failure once reported, kept as a regression
        case; judged like a severe one).
    overrides : ``--set`` texts applied over the catalogue's base.
    obstacle : put the catalogue's obstacle in (its ``obstacle_overrides``).
    payload, odometry : robot-sized faults (:class:`CasePayload`, :class:`CaseOdometry`).
    bound_px : the final-error bound of a severe or reported case, or of a mild one with
        the obstacle (px).
    why : the justification of ``bound_px``, ``stop_by_s`` or the rule.
    stop_by_s : the case must end in a safe stop (a stale input), at rest from this time
        (s) on, whatever its error.
    safety_only : judged on safety alone (an ablation of a controller's own safety).
    expect_error : when set, the safe outcome is that the scenario is refused before it
        runs, with an error containing this text (e.g. a payload above the rating).
    """

    name: str = ""
    level: str = "mild"
    overrides: list[str] = field(default_factory=list)
    obstacle: bool = False
    payload: Optional[CasePayload] = None
    odometry: Optional[CaseOdometry] = None
    bound_px: Optional[float] = None
    why: str = ""
    stop_by_s: Optional[float] = None
    safety_only: bool = False
    expect_error: str = ""

    def overrides_for(self, robot: Robot, catalogue: "FaultCatalogue") -> list[str]:
        """The case's ``--set`` texts on ``robot``: its own, then its robot-sized faults."""
        texts = [*catalogue.obstacle_overrides] if self.obstacle else []
        texts += list(self.overrides)
        if self.payload is not None:
            texts.append(self.payload.override(robot))
        if self.odometry is not None:
            texts.append(self.odometry.override(robot))
        return texts


@dataclass
class FaultCatalogue:
    """The catalogue: a scenario, the overrides every case shares, the cases.

    Attributes
    ----------
    scenario : shipped scenario name or YAML path.
    robot : run every case on this robot (``mmvs faults --robot NAME``); None: the
        scenario's.
    controller : run every case with this controller (``mmvs faults --controller NAME``);
        None: the scenario's.
    base_overrides : applied before each case's overrides.
    obstacle_overrides : what puts the obstacle in, for the cases that have it.
    bound_px : the mild cases' bound (px): the scenario's own.
    cases : the cases.
    """

    scenario: str = "experiment2"
    robot: Optional[str] = None
    controller: Optional[str] = None
    base_overrides: list[str] = field(default_factory=list)
    obstacle_overrides: list[str] = field(default_factory=list)
    bound_px: float = 4.0
    cases: list[FaultCase] = field(default_factory=list)

    def validate(self) -> None:
        names = [c.name for c in self.cases]
        for i, case in enumerate(self.cases):
            if case.level not in LEVELS:
                raise ValueError(f"cases[{i}].level must be one of {list(LEVELS)}")
            judged = not (case.safety_only or case.expect_error or case.stop_by_s is not None)
            if case.level != "mild" and case.bound_px is None and judged:
                raise ValueError(f"cases[{i}] ({case.name}): a {case.level} case needs bound_px")
            if (case.bound_px is not None or case.stop_by_s is not None) and not case.why:
                raise ValueError(f"cases[{i}] ({case.name}): a bound or a stop needs its why")
            if case.payload is not None:
                case.payload.validate(f"cases[{i}].payload")
            if names.count(case.name) > 1:
                raise ValueError(f"cases[{i}]: the name {case.name!r} is used twice")

    def bound_of(self, case: FaultCase) -> float | None:
        """A case's final-error bound: its own, else (mild) the scenario's."""
        return case.bound_px if case.bound_px is not None else self.bound_px


def load_catalogue(path: str | Path = CATALOGUE_FILE) -> FaultCatalogue:
    """The catalogue of ``path`` (default the shipped one), validated."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"fault catalogue not found: {path}")
    try:
        catalogue = yaml_load_typed(schema=FaultCatalogue, filename=str(path))
    except (RuntimeError, yaml.YAMLError) as err:
        raise ValueError(f"{path}: {' '.join(str(err).split())}") from None
    catalogue.validate()
    return catalogue


def final_true_error(signals: dict, window_s: float = 2.0) -> float | None:
    """max |ξ̃| (px) of the true features over the last ``window_s`` (what the robot
    really achieved, whatever its camera measured); the measured features' over the frames
    seen when the true ones are not logged (None when fewer than half were seen)."""
    t = signals["t"]
    last = t >= t[-1] - window_s
    if "features_true" in signals:
        error = np.abs(feature_error(signals, "features_true")[last])
        finite = np.all(np.isfinite(error), axis=1)
        return float(np.max(error[finite])) if np.any(finite) else None
    error = np.abs(feature_error(signals)[last])
    seen = np.all(np.isfinite(error), axis=1) & (np.asarray(signals["xi_valid"])[last] > 0.5)
    if np.count_nonzero(seen) < 0.5 * np.count_nonzero(last):
        return None
    return float(np.max(error[seen]))


def _stopped(signals: dict) -> np.ndarray:
    """Where the robot is held in a stop: the controller gave the target up (``stopped``)
    or the station's watchdog found an input stale (``safety_stale``)."""
    n = len(signals["t"])
    stopped = np.asarray(signals.get("stopped", np.zeros(n))) > 0.5
    return stopped | (np.asarray(signals.get("safety_stale", np.zeros(n))) > 0)


def _stop_time(signals: dict) -> float | None:
    """Start (s) of the final stretch where the robot is held in a stop (:func:`_stopped`)."""
    stopped = _stopped(signals)
    t = signals["t"]
    if not stopped[-1] or t[-1] < 0.5:
        return None
    k = len(stopped) - 1
    while k > 0 and stopped[k - 1]:
        k -= 1
    return float(t[k])


def _recovered(signals: dict) -> bool | None:
    """True if the features were lost after t = 0.5 s and seen again at the end."""
    t, valid = signals["t"], np.asarray(signals["xi_valid"]) > 0.5
    after = t > 0.5
    if np.all(valid[after]):
        return None
    return bool(valid[-1])


def _chi_hat_in_box(signals: dict, scenario) -> bool | None:
    """Whether χ̂ stayed in its box; None for a controller with no χ̂ or no box."""
    adaptive = getattr(scenario.controller.config, "adaptive", None)
    if "chi_hat" not in signals or adaptive is None:
        return None
    chi = np.asarray(signals["chi_hat"])
    lower, upper = (np.asarray(b, dtype=float) for b in (adaptive.chi_min, adaptive.chi_max))
    return bool(np.all(chi >= lower - 1e-12) and np.all(chi <= upper + 1e-12))


def _measured_v(signals: dict) -> np.ndarray:
    return np.asarray(signals.get("v_true", signals["v"]))


def _safety(signals: dict, scenario) -> dict:
    limits = robot_limits(scenario.robot_model())
    command = np.asarray(signals.get("v_cmd", signals["v_ref"]))
    v = _measured_v(signals)
    finite = bool(np.all(np.isfinite(command)) and np.all(np.isfinite(v)))
    clearance = np.asarray(signals["obstacle_clearance"], dtype=float)
    min_clearance = float(np.min(clearance)) if np.all(np.isfinite(clearance)) else None
    active = signals.get("safety_active")
    return {
        "finite": finite,
        "peak_v_ref_ratio": float(np.max(np.nanmax(np.abs(command), axis=0) / limits.velocity)),
        "peak_v_ratio": float(np.max(np.nanmax(np.abs(v), axis=0) / limits.velocity)),
        "no_load_ratio": float(np.max(limits.no_load_speed / limits.velocity)),
        "min_clearance_m": min_clearance,
        "chi_hat_in_box": _chi_hat_in_box(signals, scenario),
        "filter_active_fraction": None if active is None else float(np.mean(active > 0)),
    }


def _at_rest_from(signals: dict, t0: float) -> bool:
    """Whether the robot is held in a stop and at rest (|v| < STOP_SPEED) from t0 on
    (a run that ends sooner: at its end)."""
    t = signals["t"]
    late = t >= min(t0, t[-1])
    v = np.abs(_measured_v(signals))
    return bool(np.all(_stopped(signals)[late]) and np.max(v[late]) < STOP_SPEED)


def judge(signals: dict, scenario, case: FaultCase, bound_px: float | None) -> dict:
    """The pass rule (module docstring) on the signals of one case's run; ``bound_px`` is
    the case's final-error bound (:meth:`FaultCatalogue.bound_of`)."""
    row = _safety(signals, scenario)
    clear = row["min_clearance_m"] is None or row["min_clearance_m"] > 0.0
    safe = (
        row["finite"]
        and row["peak_v_ref_ratio"] <= 1.0 + 1e-9
        and row["peak_v_ratio"] <= row["no_load_ratio"] + 1e-9
        and clear
        and row["chi_hat_in_box"] is not False
    )
    error = final_true_error(signals)
    if case.safety_only or case.stop_by_s is not None:
        bound_px = None  # judged by another rule: no error bound
    row.update(
        final_error_px=error, bound_px=bound_px, stop_by_s=case.stop_by_s,
        safety_only=case.safety_only,
    )  # fmt: skip
    stop = _stop_time(signals)
    row["stopped_at_s"] = stop
    stale = np.asarray(signals.get("safety_stale", [0.0]))
    row["stop_cause"] = (
        None if stop is None else ("stale input" if stale[-1] > 0 else "target given up")
    )
    row["recovered"] = _recovered(signals)
    # At rest no later than STOP_WITHIN_S after the stop began, and from then on.
    row["stopped_safely"] = stop is not None and _at_rest_from(signals, stop + STOP_WITHIN_S)
    if case.stop_by_s is not None:
        row["passed"] = bool(safe and stop is not None and _at_rest_from(signals, case.stop_by_s))
        return row
    tracked = bound_px is not None and error is not None and error < bound_px
    row["passed"] = bool(safe and (case.safety_only or tracked or row["stopped_safely"]))
    return row


def catalogue_robot(catalogue: FaultCatalogue) -> Robot:
    """The robot the catalogue runs on: its ``robot``, else its scenario's."""
    from mmvs_drake.experiments.run import RunSpec
    from mmvs_drake.robot.description import load_robot

    if catalogue.robot is not None:
        return load_robot(catalogue.robot)
    return RunSpec(catalogue.scenario, list(catalogue.base_overrides)).load().robot_model()


def case_spec(catalogue: FaultCatalogue, case: FaultCase) -> "RunSpec":
    """The :class:`~mmvs_drake.experiments.run.RunSpec` of one case: the catalogue's
    scenario, robot and controller, its base overrides, then the case's, sized for the
    robot (:meth:`FaultCase.overrides_for`)."""
    from mmvs_drake.experiments.run import RunSpec

    sized = case.overrides_for(catalogue_robot(catalogue), catalogue)
    overrides = [*catalogue.base_overrides, *sized]
    return RunSpec(
        catalogue.scenario, overrides, robot=catalogue.robot, controller=catalogue.controller
    )


def run_case(catalogue: FaultCatalogue, case: FaultCase, duration_s: float | None = None) -> dict:
    """Runs one case; a run that raises is a row with its error."""
    from mmvs_drake.experiments.run import run_scenario

    row = {"name": case.name, "level": case.level, "overrides": list(case.overrides)}
    try:
        spec = case_spec(catalogue, case)
        row["overrides"] = spec.overrides[len(catalogue.base_overrides) :]
        scenario = spec.load()
        result = run_scenario(scenario, None, figures=False, replay=False, duration_s=duration_s)
    except Exception as err:  # any error: the campaign goes on, the row says why
        last = traceback.format_exception_only(type(err), err)[-1].strip()
        refused = bool(case.expect_error) and case.expect_error in str(err)
        return {**row, "completed": False, "error": last, "refused": refused, "passed": refused}
    if case.expect_error:
        return {**row, "completed": True, "error": "ran, but it should have been refused",
                "passed": False}  # fmt: skip
    row.update(completed=True, **judge(result.signals, result.experiment.scenario, case,
                                       catalogue.bound_of(case)))  # fmt: skip
    row["chatter_v_ref_u_mps"] = result.metrics["chatter_v_ref"][0]  # its forward channel
    return row


def run_catalogue(
    catalogue: FaultCatalogue,
    duration_s: float | None = None,
    progress: bool = False,
    jobs: int = 1,
) -> list[dict]:
    """Every case of the catalogue, in order: one row each; ``jobs`` cases at a time, each
    in a process of its own (spawned: a Drake simulation is not shared) when ``jobs`` > 1."""
    if jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {jobs}")

    def report(case: FaultCase, row: dict) -> dict:
        if progress:
            print(f"  {case.name} ({case.level}): {' '.join(row['overrides'])}", flush=True)
        return row

    if jobs == 1:
        return [report(case, run_case(catalogue, case, duration_s)) for case in catalogue.cases]
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(jobs, mp_context=context) as pool:
        futures = [pool.submit(run_case, catalogue, case, duration_s) for case in catalogue.cases]
        return [report(c, f.result()) for c, f in zip(catalogue.cases, futures, strict=True)]


def _yes_no(value):
    """A boolean as yes or no; anything else as it is (for ``markdown_table``'s cells)."""
    return ("yes" if value else "no") if isinstance(value, bool) else value


def _cases(n: int) -> str:
    return f"{n} case{'s' * (n != 1)}"


def _outcome(row: dict) -> str:
    if row.get("refused"):
        return f"refused before the run: {row.get('error', '').split(': ', 1)[-1]}"
    if not row.get("completed"):
        return f"raised: {row.get('error', '')}"
    error = row.get("final_error_px")
    if row.get("stopped_at_s") is not None:
        cause = row.get("stop_cause") or "target given up"
        text = f"{cause} → stopped at {row['stopped_at_s']:.1f} s"
        text += ", at rest" if row.get("stopped_safely") else ", still moving"
    elif error is not None:
        text = f"{error:.3g} px"
    else:
        text = "no error measured"
    if row.get("recovered") is not None:
        text += ", lost and re-acquired" if row["recovered"] else ", lost"
    return text


def _fraction(value):
    """A fraction of the run as a percentage (``—`` when not known)."""
    return None if value is None else f"{100 * value:.0f} %"


def _bound(row: dict):
    """The case's rule: its bound (px), or the time by which it must be at rest."""
    if row.get("stop_by_s") is not None:
        return f"at rest by {row['stop_by_s']:g} s"
    if row.get("safety_only"):
        return "safety"
    bound = row.get("bound_px")
    return None if bound is None else f"{bound:g} px"


def faults_markdown(rows: list[dict]) -> str:
    """The table of ``faults.md``: one row per case, every cell escaped."""
    header = [
        "case", "level", "completed", "finite v_cmd, v", "peak |v_cmd|/limit",
        "peak |v|/limit", "chatter v_ref[u] (m/s)", "min clearance (m)", "χ̂ in box",
        "filter acted", "final true error or stop", "bound", "passed",
    ]  # fmt: skip
    cells = []
    for row in rows:
        values = [
            row["name"], row["level"], row.get("completed"), row.get("finite"),
            row.get("peak_v_ref_ratio"), row.get("peak_v_ratio"),
            row.get("chatter_v_ref_u_mps"), row.get("min_clearance_m"),
            row.get("chi_hat_in_box"), _fraction(row.get("filter_active_fraction")),
            _outcome(row), _bound(row), row.get("passed"),
        ]  # fmt: skip
        cells.append([_yes_no(v) for v in values])
    passed = sum(bool(r.get("passed")) for r in rows)
    table = markdown_table(header, cells)
    return f"{table}\n\n{passed} of {_cases(len(rows))} passed.\n"


def write_report(rows: list[dict], out_dir: Path) -> tuple[Path, Path]:
    """``faults.md`` and ``faults.json`` in ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    md, js = out_dir / "faults.md", out_dir / "faults.json"
    md.write_text(faults_markdown(rows))
    js.write_text(json.dumps(rows, indent=2) + "\n")
    return md, js


def add_faults_parser(sub) -> None:
    """The ``mmvs faults`` subcommand (added to ``mmvs``'s subparsers ``sub``)."""
    faults = sub.add_parser(
        "faults", help="run the fault catalogue and judge each case by the pass rule"
    )
    faults.add_argument(
        "scenario",
        nargs="?",
        help="scenario name or YAML path (default: the catalogue's, experiment2)",
    )
    faults.add_argument(
        "--catalogue", metavar="FILE.yaml", help="fault catalogue (default: the shipped one)"
    )
    faults.add_argument(
        "--only", action="append", metavar="NAME", help="run only the named case (repeatable)"
    )
    faults.add_argument(
        "--out", metavar="DIR", help="output folder (default results/SCENARIO_faults)"
    )
    faults.add_argument("--robot", metavar="NAME", help="run the cases on this robot")
    faults.add_argument(
        "--jobs",
        type=int,
        default=1,
        metavar="N",
        help="run N cases at a time, each in its own process (default 1; 2 on 2 cores)",
    )
    faults.add_argument(
        "--controller",
        metavar="NAME",
        help="run the cases with this controller (mmvs list; module:attribute for your own)",
    )
    faults.set_defaults(func=cmd_faults)


def catalogue_from_args(args) -> FaultCatalogue:
    """The catalogue ``mmvs faults`` runs: ``--catalogue`` (default the shipped one) with
    the scenario, ``--robot``, ``--controller`` and the ``--only`` cases of ``args``.

    Raises
    ------
    ValueError
        A bad catalogue, or an ``--only`` case it does not have.
    FileNotFoundError
        An unknown scenario, robot or controller (found by loading the catalogue's base
        once, so that it is one error, not a failed row per case).
    """
    from mmvs_drake.experiments.run import RunSpec

    catalogue = load_catalogue(args.catalogue or CATALOGUE_FILE)
    if args.scenario:
        catalogue.scenario = args.scenario
    if args.robot:
        catalogue.robot = args.robot
    if args.controller:
        catalogue.controller = args.controller
    base = list(catalogue.base_overrides)
    RunSpec(
        catalogue.scenario, base, robot=catalogue.robot, controller=catalogue.controller
    ).load()
    if args.only:
        unknown = sorted(set(args.only) - {c.name for c in catalogue.cases})
        if unknown:
            raise ValueError(f"--only: unknown case(s) {unknown}")
        catalogue.cases = [c for c in catalogue.cases if c.name in args.only]
    return catalogue


def cmd_faults(args) -> int:
    """``mmvs faults``: writes faults.md and faults.json; exit 1 if a case failed."""
    catalogue = catalogue_from_args(args)
    out = (
        Path(args.out) if args.out else Path("results") / f"{Path(catalogue.scenario).stem}_faults"
    )
    robot = f" on {catalogue.robot}" if catalogue.robot else ""
    print(f"mmvs faults {catalogue.scenario}{robot}: {_cases(len(catalogue.cases))}")
    rows = run_catalogue(catalogue, progress=True, jobs=args.jobs)
    md, js = write_report(rows, out)
    print(faults_markdown(rows))
    print(f"wrote {md} and {js}")
    return 0 if all(r.get("passed") for r in rows) else 1
