"""The campaign report's scatter figure (campaigns.report.save_scatter_figure): its layout."""

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

from mmvs_drake.campaigns.report import METRICS, save_scatter_figure


def _frame(keys: list[str], n: int = 12) -> pd.DataFrame:
    rng = np.random.default_rng(8)
    rows = {
        "controller": ["paper+adaptive"] * (n // 2) + ["paper+none"] * (n - n // 2),
        "passed": rng.uniform(size=n) > 0.3,
        **{f"vary:{key}": rng.uniform(0.05, 0.4, n) for key in keys},
        **{column: rng.uniform(0.0, 1.0, n) for column in METRICS},
    }
    return pd.DataFrame(rows)


@pytest.mark.parametrize("keys", [["target.speed_mps"], ["target.speed_mps", "seed_offset"]])
def test_scatter_figure_holds_its_title_and_one_panel_per_metric_and_key(
    keys, tmp_path, monkeypatch
):
    drawn = []
    monkeypatch.setattr(plt, "close", drawn.append)  # keep the figure to measure it
    assert save_scatter_figure(_frame(keys), tmp_path / "fig_scatter.png").is_file()
    monkeypatch.undo()
    (fig,) = drawn
    fig.canvas.draw()
    extent = fig._suptitle.get_window_extent()
    assert 0 <= extent.x0 and extent.x1 <= fig.bbox.width  # not cut off
    assert fig.bbox.width >= 640
    axes = [ax for ax in fig.axes if ax.has_data()]
    assert len(axes) == len(METRICS) * len(keys)
    # Every panel names its metric and its key.
    ylabels = {ax.get_ylabel() for ax in axes}
    assert all(any(title in label for label in ylabels) for title, _ in METRICS.values())
    assert {ax.get_xlabel() for ax in axes if ax.get_xlabel()} == set(keys)
    plt.close(fig)
