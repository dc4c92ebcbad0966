"""The fault catalogue: each fault at a mild and a severe level, run and judged.

The catalogue is data (``mmvs_drake/scenarios/catalogues/faults.yaml``, a
:class:`FaultCatalogue`): a scenario, the overrides every case shares, and
the cases, each a list of ``--set`` overrides with its level and, for a
severe case, its error bound and why. :func:`run_catalogue` runs every case
and :func:`judge` applies the pass rule to its signals:

- no NaN or Inf in v_ref or v;
- |v| ≤ 1.05 × the robot's limit, |v_ref| ≤ the limit (``robot_limits(robot)``);
- clearance > 0 (when there is an obstacle);
- χ̂ in its box (``controller.adaptive.chi_min`` … ``chi_max``), for a controller that
  offers ``chi_hat`` and has such a box;
- and either the final error is under the case's bound, or the robot stopped
  safely: |v| < 0.01 within 2 s of the controller giving the target up (its
  ``stopped`` output). A case meant to collide (``safety_only``) is judged on
  safety alone.

``mmvs faults [SCENARIO]`` writes ``faults.md`` (a valid Markdown table) and
``faults.json``.
"""

# No `from __future__ import annotations`: yaml_load_typed reads field types at run time.
import json
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Optional

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed

from mmvs_drake.experiments.markdown import markdown_table
from mmvs_drake.experiments.metrics import feature_error
from mmvs_drake.robot.limits import robot_limits

if TYPE_CHECKING:
    from mmvs_drake.experiments.run import RunSpec

#: The shipped catalogue.
CATALOGUE_FILE = Path(__file__).resolve().parents[1] / "scenarios" / "catalogues" / "faults.yaml"
#: |v| may exceed the limit by this factor (a motor at its no-load speed).
V_MARGIN = 1.05
#: A stopped robot moves slower than this (m/s, rad/s), 2 s after giving the target up.
STOP_SPEED = 0.01
STOP_WITHIN_S = 2.0
LEVELS = ("mild", "severe", "reported")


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
    bound_px : the final-error bound of a severe or reported case (px).
    why : the justification of ``bound_px``.
    safety_only : judged on safety alone (an ablation meant to collide).
    expect_error : when set, the safe outcome is that the scenario is refused before it
        runs, with an error containing this text (e.g. a payload above the rating).
    """

    name: str = ""
    level: str = "mild"
    overrides: list[str] = field(default_factory=list)
    bound_px: Optional[float] = None
    why: str = ""
    safety_only: bool = False
    expect_error: str = ""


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
    bound_px : the mild cases' bound (px): the scenario's own.
    cases : the cases.
    """

    scenario: str = "experiment2"
    robot: Optional[str] = None
    controller: Optional[str] = None
    base_overrides: list[str] = field(default_factory=list)
    bound_px: float = 4.0
    cases: list[FaultCase] = field(default_factory=list)

    def validate(self) -> None:
        names = [c.name for c in self.cases]
        for i, case in enumerate(self.cases):
            if case.level not in LEVELS:
                raise ValueError(f"cases[{i}].level must be one of {list(LEVELS)}")
            judged = not (case.safety_only or case.expect_error)
            if case.level != "mild" and case.bound_px is None and judged:
                raise ValueError(f"cases[{i}] ({case.name}): a {case.level} case needs bound_px")
            if names.count(case.name) > 1:
                raise ValueError(f"cases[{i}]: the name {case.name!r} is used twice")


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


def final_error_over_valid_frames(signals: dict, window_s: float = 2.0) -> float | None:
    """max |ξ̃| (px) over the frames seen in the last ``window_s``; None when fewer than half
    of them were seen (a camera that drops frames is judged on the frames it delivers)."""
    t = signals["t"]
    last = t >= t[-1] - window_s
    error = np.abs(feature_error(signals)[last])
    seen = np.all(np.isfinite(error), axis=1) & (np.asarray(signals["xi_valid"])[last] > 0.5)
    if np.count_nonzero(seen) < 0.5 * np.count_nonzero(last):
        return None
    return float(np.max(error[seen]))


def _stop_time(signals: dict) -> float | None:
    """Start (s) of the final stretch where the controller has given the target up."""
    stopped = np.asarray(signals.get("stopped", np.zeros(len(signals["t"])))) > 0.5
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


def _safety(signals: dict, scenario) -> dict:
    limits = robot_limits(scenario.robot_model()).velocity
    v_ref, v = np.asarray(signals["v_ref"]), np.asarray(signals.get("v_true", signals["v"]))
    finite = bool(np.all(np.isfinite(v_ref)) and np.all(np.isfinite(v)))
    peak_v_ref = np.nanmax(np.abs(v_ref), axis=0)
    peak_v = np.nanmax(np.abs(v), axis=0)
    clearance = np.asarray(signals["obstacle_clearance"], dtype=float)
    min_clearance = float(np.min(clearance)) if np.all(np.isfinite(clearance)) else None
    return {
        "finite": finite,
        "peak_v_ref_ratio": float(np.max(peak_v_ref / limits)),
        "peak_v_ratio": float(np.max(peak_v / limits)),
        "min_clearance_m": min_clearance,
        "chi_hat_in_box": _chi_hat_in_box(signals, scenario),
    }


def judge(signals: dict, scenario, case: FaultCase, mild_bound_px: float) -> dict:
    """The pass rule (module docstring) on the signals of one case's run."""
    row = _safety(signals, scenario)
    # An ablation meant to collide (safety_only) is not judged on clearance.
    clear = case.safety_only or row["min_clearance_m"] is None or row["min_clearance_m"] > 0.0
    safe = (
        row["finite"]
        and row["peak_v_ref_ratio"] <= 1.0 + 1e-9
        and row["peak_v_ratio"] <= V_MARGIN
        and clear
        and row["chi_hat_in_box"] is not False
    )
    bound = mild_bound_px if case.level == "mild" else case.bound_px
    error = final_error_over_valid_frames(signals)
    row.update(final_error_px=error, bound_px=bound)
    stop = _stop_time(signals)
    row["stopped_at_s"] = stop
    row["recovered"] = _recovered(signals)
    stopped_safely = False
    if stop is not None:
        # At rest no later than STOP_WITHIN_S after giving up, and from then on (a run
        # that ends sooner must be at rest at its end already).
        t, v = signals["t"], np.abs(np.asarray(signals.get("v_true", signals["v"])))
        late = t >= min(stop + STOP_WITHIN_S, t[-1])
        stopped_safely = bool(np.max(v[late]) < STOP_SPEED)
    row["stopped_safely"] = stopped_safely
    tracked = bound is not None and row["final_error_px"] is not None
    tracked = tracked and row["final_error_px"] < bound
    row["passed"] = bool(safe and (case.safety_only or tracked or stopped_safely))
    return row


def case_spec(catalogue: FaultCatalogue, case: FaultCase) -> "RunSpec":
    """The :class:`~mmvs_drake.experiments.run.RunSpec` of one case: the catalogue's
    scenario, robot and controller, its base overrides, then the case's."""
    from mmvs_drake.experiments.run import RunSpec

    overrides = [*catalogue.base_overrides, *case.overrides]
    return RunSpec(
        catalogue.scenario, overrides, robot=catalogue.robot, controller=catalogue.controller
    )


def run_case(catalogue: FaultCatalogue, case: FaultCase, duration_s: float | None = None) -> dict:
    """Runs one case; a run that raises is a row with its error."""
    from mmvs_drake.experiments.run import run_scenario

    row = {"name": case.name, "level": case.level, "overrides": list(case.overrides)}
    try:
        scenario = case_spec(catalogue, case).load()
        result = run_scenario(scenario, None, figures=False, replay=False, duration_s=duration_s)
    except Exception as err:  # any error: the campaign goes on, the row says why
        last = traceback.format_exception_only(type(err), err)[-1].strip()
        refused = bool(case.expect_error) and case.expect_error in str(err)
        return {**row, "completed": False, "error": last, "refused": refused, "passed": refused}
    if case.expect_error:
        return {**row, "completed": True, "error": "ran, but it should have been refused",
                "passed": False}  # fmt: skip
    row.update(completed=True, **judge(result.signals, result.experiment.scenario, case,
                                       catalogue.bound_px))  # fmt: skip
    row["chatter_v_ref_u_mps"] = result.metrics["chatter_v_ref"][0]  # its forward channel
    return row


def run_catalogue(
    catalogue: FaultCatalogue, duration_s: float | None = None, progress: bool = False
) -> list[dict]:
    """Every case of the catalogue, in order: one row each."""
    rows = []
    for case in catalogue.cases:
        if progress:
            print(f"  {case.name} ({case.level}): {' '.join(case.overrides)}", flush=True)
        rows.append(run_case(catalogue, case, duration_s))
    return rows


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
        text = f"target given up → stopped at {row['stopped_at_s']:.1f} s"
        text += ", at rest" if row.get("stopped_safely") else ", still moving"
    elif error is not None:
        text = f"{error:.3g} px"
    else:
        text = "target not in view at the end"
    if row.get("recovered") is not None:
        text += ", lost and re-acquired" if row["recovered"] else ", lost"
    return text


def faults_markdown(rows: list[dict]) -> str:
    """The table of ``faults.md``: one row per case, every cell escaped."""
    header = [
        "case", "level", "completed", "finite v, v_ref", "peak |v_ref|/limit",
        "peak |v|/limit", "chatter v_ref[u] (m/s)", "min clearance (m)", "χ̂ in box",
        "final error or stop", "bound (px)", "passed",
    ]  # fmt: skip
    cells = []
    for row in rows:
        values = [
            row["name"], row["level"], row.get("completed"), row.get("finite"),
            row.get("peak_v_ref_ratio"), row.get("peak_v_ratio"),
            row.get("chatter_v_ref_u_mps"), row.get("min_clearance_m"),
            row.get("chi_hat_in_box"), _outcome(row), row.get("bound_px"), row.get("passed"),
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
    """
    catalogue = load_catalogue(args.catalogue or CATALOGUE_FILE)
    if args.scenario:
        catalogue.scenario = args.scenario
    if args.robot:
        catalogue.robot = args.robot
    if args.controller:
        catalogue.controller = args.controller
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
    print(f"mmvs faults {catalogue.scenario}: {_cases(len(catalogue.cases))}")
    rows = run_catalogue(catalogue, progress=True)
    md, js = write_report(rows, out)
    print(faults_markdown(rows))
    print(f"wrote {md} and {js}")
    return 0 if all(r.get("passed") for r in rows) else 1
