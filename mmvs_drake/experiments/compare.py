"""Controllers compared on one scenario: by default the variants of its controller.

For the paper's controller these are its compensator's ablations, which share the
scenario, the seed and χ̂(0) (``controller.initial_chi_error`` off the reference χ):
``adaptive`` updates χ̂ with eq. (24), ``fixed`` keeps the wrong χ̂(0), ``none`` sends v_c
straight to the servos. Any controllers can be given instead (``mmvs compare …
--controllers paper,ibvs,my_module:Mine``).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from mmvs_drake.control.registry import controller_class, split_choice
from mmvs_drake.experiments.markdown import markdown_table
from mmvs_drake.experiments.run import RunSpec, run_scenario

COLUMNS = (
    ("rms_velocity_tracking_error", "RMS ‖ṽ‖ platform", "{:.4f}"),
    ("true_final_max_abs_feature_error_px", "final max |ξ̃| true (px)", "{:.2f}"),
    ("final_max_abs_feature_error_px", "final max |ξ̃| measured (px)", "{:.2f}"),
    ("rms_feature_error_px", "RMS ξ̃ (px)", "{:.2f}"),
    ("min_obstacle_clearance_m", "min clearance (m)", "{:.3f}"),
    ("chi_hat_rel_change_last5s", "χ̂ change last 5 s", "{:.2e}"),
    ("realtime_factor", "realtime ×", "{:.1f}"),
)


def _cell(value, fmt: str) -> str:
    return "—" if value is None else fmt.format(value)


def comparison_table(rows: dict[str, dict]) -> str:
    """A Markdown table of the metrics of each controller, with the change against the one
    without compensation (``…+none``) when it ran."""
    header = ["controller", *(title for _, title, _ in COLUMNS), "ṽ vs none"]
    none = [name for name in rows if name.endswith("+none") or name == "none"]
    base = rows[none[0]].get("rms_velocity_tracking_error") if none else None
    table_rows = []
    for mode, metrics in rows.items():
        cells = [_cell(metrics.get(key), fmt) for key, _, fmt in COLUMNS]
        value = metrics.get("rms_velocity_tracking_error")
        change = "—" if not base or value is None else f"{100.0 * (value - base) / base:+.1f} %"
        table_rows.append([mode, *cells, change])
    return markdown_table(header, table_rows)


def _summary(metrics: dict) -> str:
    """``RMS ‖ṽ‖ platform 0.0123, final max |ξ̃| (px) 1.71``: the run's line on the console."""
    return ", ".join(f"{title} {_cell(metrics.get(key), fmt)}" for key, title, fmt in COLUMNS[:2])


def default_choices(spec: RunSpec) -> list[str]:
    """The controllers compared by default: the variants of the run's controller
    (``paper+adaptive``, ``paper+fixed``, ``paper+none``), or itself if it has none."""
    name = spec.controller or spec.load().controller.name
    base, _ = split_choice(name)
    variants = controller_class(base).variants
    return [f"{base}+{v}" for v in variants] or [base]


def compare_controllers(
    spec: RunSpec,
    out_dir: Path | None = None,
    progress: bool = False,
    choices: list[str] | None = None,
) -> tuple[dict[str, dict], str]:
    """Runs ``spec`` once per controller of ``choices`` (default :func:`default_choices`);
    returns (metrics by controller, table).

    With ``progress``, each run's progress bar (on a terminal) and then its line,
    ``controller NAME: RMS ‖ṽ‖ platform …, final max |ξ̃| (px) …``.
    """
    choices = choices or default_choices(spec)
    rows: dict[str, dict] = {}
    name = None
    for choice in choices:
        scenario = dataclasses.replace(spec, controller=choice).load()
        name = scenario.name
        sub = None if out_dir is None else Path(out_dir) / choice.replace(":", "_")
        result = run_scenario(scenario, sub, progress=progress, figures=False, replay=False)
        rows[choice] = result.metrics
        if progress:
            print(f"controller {choice}: {_summary(result.metrics)}", flush=True)
    text = comparison_table(rows)
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "comparison.json").write_text(json.dumps(rows, indent=2) + "\n")
        (out / "comparison.md").write_text(f"# {name}: controllers compared\n\n{text}\n")
    return rows, text
