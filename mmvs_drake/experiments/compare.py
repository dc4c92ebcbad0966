"""Controller ablations of a scenario: adaptive, fixed (wrong) parameters, no compensation.

The three runs share the scenario, the seed and the initial χ̂(0) (the
scenario's ``initial_chi_error`` off the reference χ): ``adaptive`` updates
χ̂ with eq. (24), ``fixed`` keeps the wrong χ̂(0), ``none`` sends v_c straight
to the servos.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from mmvs_drake.control.adaptive_compensator import MODES
from mmvs_drake.experiments.markdown import markdown_table
from mmvs_drake.experiments.run import run_scenario
from mmvs_drake.scenarios.scenario import Scenario

COLUMNS = (
    ("rms_velocity_tracking_error", "RMS ‖ṽ‖ platform", "{:.4f}"),
    ("final_max_abs_feature_error_px", "final max |ξ̃| (px)", "{:.2f}"),
    ("rms_feature_error_px", "RMS ξ̃ (px)", "{:.2f}"),
    ("min_obstacle_clearance_m", "min clearance (m)", "{:.3f}"),
    ("chi_hat_rel_change_last5s", "χ̂ change last 5 s", "{:.2e}"),
    ("realtime_factor", "realtime ×", "{:.1f}"),
)


def _cell(value, fmt: str) -> str:
    return "—" if value is None else fmt.format(value)


def comparison_table(rows: dict[str, dict]) -> str:
    """A Markdown table of the metrics of each mode, with the change against ``none``."""
    header = ["controller", *(title for _, title, _ in COLUMNS), "ṽ vs none"]
    base = rows.get("none", {}).get("rms_velocity_tracking_error")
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


def compare_controllers(
    scenario: Scenario, out_dir: Path | None = None, progress: bool = False, modes=MODES
) -> tuple[dict[str, dict], str]:
    """Runs ``scenario`` once per controller mode; returns (metrics by mode, table).

    With ``progress``, each run's progress bar (on a terminal) and then its line,
    ``controller MODE: RMS ‖ṽ‖ platform …, final max |ξ̃| (px) …``.
    """
    rows: dict[str, dict] = {}
    for mode in modes:
        variant = dataclasses.replace(
            scenario, adaptive=dataclasses.replace(scenario.adaptive, mode=mode)
        )
        sub = None if out_dir is None else Path(out_dir) / mode
        result = run_scenario(variant, sub, progress=progress, figures=False, replay=False)
        rows[mode] = result.metrics
        if progress:
            print(f"controller {mode}: {_summary(result.metrics)}", flush=True)
    text = comparison_table(rows)
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "comparison.json").write_text(json.dumps(rows, indent=2) + "\n")
        (out / "comparison.md").write_text(f"# {scenario.name}: controller ablations\n\n{text}\n")
    return rows, text
