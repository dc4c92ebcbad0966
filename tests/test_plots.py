"""The paper's figures (mmvs_drake.experiments.plots): what each names, on made-up signals."""

import matplotlib.pyplot as plt
import numpy as np
import pytest
from paper_robot import PIONEER

from mmvs_drake.experiments.plots import (
    FIGURES,
    PAPER_FIGURES,
    chi_hat_figure,
    draw_figures,
    platform_command_figure,
    stroboscopic_figure,
)


def _signals(n: int = 40, obstacle: bool = True) -> dict[str, np.ndarray]:
    """The signals the figures read, for the default robot (q of 6, v of 5), seeded."""
    rng = np.random.default_rng(5)
    t = np.linspace(0.0, 4.0, n)
    q = np.zeros((n, 6))
    q[:, 0], q[:, 3:] = 0.5 * t, [0.0, 0.35, -0.15]
    target_p = np.column_stack([2.0 + 0.1 * t, 0.2 * t, np.full(n, 0.6)])
    p_WM = np.column_stack([target_p[:, :2], target_p[:, 2] + 0.3, target_p])
    v_c = np.column_stack([0.2 + 0.01 * rng.standard_normal(n), 0.05 * np.sin(t), *[0 * t] * 3])
    return {
        "t": t,
        "features": rng.uniform(-100, 100, (n, 4)),
        "xi_d": np.array([0.0, -50.0, 50.0]),
        "v_c": v_c,
        "v_ref": v_c + 0.01,
        "v": v_c - 0.01,
        "q": q,
        "target_p": target_p,
        "p_WM": p_WM,
        "target_v": np.tile([0.1, 0.2, 0.0], (n, 1)),
        "target_v_hat": np.tile([0.1, 0.2, 0.0], (n, 1)) + 0.01,
        "chi_hat": np.tile([0.2, 0.1, 0.0, 1.0, 0.0, 1.0], (n, 1)),
        "chi_true": np.array([0.18, 0.13, 0.0, 1.02, 0.01, 1.03]),
        "obstacle": np.array([2.4, 0.0, 0.15, 0.35] if obstacle else [np.nan] * 4),
    }


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _legend_texts(ax) -> list[str]:
    return [text.get_text() for text in ax.get_legend().get_texts()]


def test_chi_hat_figure_labels_its_axis_and_names_the_dotted_true_chi():
    s = _signals()
    ax = chi_hat_figure(s).axes[0]
    assert "chi" in ax.get_ylabel()
    texts = _legend_texts(ax)
    assert texts[:6] == [f"$\\hat\\chi_{{{i}}}$" for i in range(1, 7)]
    handles = ax.get_legend().legend_handles
    (dotted,) = [h for h, t in zip(handles, texts, strict=True) if "plant" in t]
    assert dotted.get_linestyle() == ":"
    # Drawn: one dotted line per true parameter, at its value.
    levels = [line.get_ydata()[0] for line in ax.get_lines() if line.get_linestyle() == ":"]
    np.testing.assert_allclose(levels, s["chi_true"])
    # Without a true χ there is no dotted line to name.
    del s["chi_true"]
    assert not any("plant" in t for t in _legend_texts(chi_hat_figure(s).axes[0]))


def test_stroboscopic_figure_has_a_legend_for_robot_target_paths_and_obstacle():
    texts = " | ".join(_legend_texts(stroboscopic_figure(_signals(), PIONEER).axes[0]))
    for what in ("robot:", "target:", "robot's path", "target's path", "obstacle", "instant"):
        assert what in texts, what
    texts = " | ".join(
        _legend_texts(stroboscopic_figure(_signals(obstacle=False), PIONEER).axes[0])
    )
    assert "obstacle" not in texts and "robot's path" in texts


def test_platform_commands_draw_v_c_as_a_band_under_v_ref_and_v():
    for ax in platform_command_figure(_signals(), PIONEER).axes:
        lines = {line.get_label(): line for line in ax.get_lines()}
        v_c = lines["$v_c$ (kinematic)"]
        others = [lines["$v_{ref}$ (to servos)"], lines["$v$ (measured)"]]
        # Wider than both lines drawn over it, so that it shows around them.
        assert all(v_c.get_linewidth() > 3 * o.get_linewidth() for o in others)
        assert ax.get_lines().index(v_c) == 0
        assert others[1].get_linestyle() != others[0].get_linestyle()


def test_platform_commands_draw_v_ref_with_its_one_second_mean():
    """The dotted line is v_ref's centred 1 s mean (the chatter metric's reference): a
    5 Hz sinusoid about a ramp, sampled at 25 Hz over 4 s, gives the ramp where the
    window fits, NaN at the edges."""
    s = _signals(n=101)
    s["v_ref"] = np.outer(0.1 + 0.05 * s["t"], np.ones(5))
    s["v_ref"][:, 0] += 0.02 * np.sin(2 * np.pi * 5.0 * s["t"])
    ax = platform_command_figure(s, PIONEER).axes[0]
    mean = {line.get_label(): line for line in ax.get_lines()}["$v_{ref}$, 1 s mean"]
    y = mean.get_ydata()
    assert np.all(np.isnan(y[:12])) and np.all(np.isnan(y[-12:]))
    np.testing.assert_allclose(y[12:-12], 0.1 + 0.05 * s["t"][12:-12], atol=1e-12)


@pytest.mark.parametrize("scenario", ["experiment1", "experiment2", "my_scenario"])
def test_titles_name_the_papers_figures_of_the_shipped_experiments(scenario):
    figures = draw_figures(_signals(), PIONEER, scenario=scenario)
    assert list(figures) == list(FIGURES)
    numbers = PAPER_FIGURES.get(scenario, {})
    for name, fig in figures.items():
        title = fig.axes[0].get_title()
        if name in numbers:
            assert title.endswith(f"the paper's Fig. {numbers[name]}"), (name, title)
        else:
            assert "paper's Fig." not in title, (name, title)
    if scenario == "experiment2":  # its feature errors and commands are the paper's 11-13
        assert [numbers[f] for f in list(FIGURES)[1:4]] == [11, 12, 13]


def test_a_figure_whose_signals_the_controller_does_not_offer_is_not_drawn():
    s = _signals()
    for name in ("chi_hat", "target_v_hat", "v_c"):
        del s[name]
    figures = draw_figures(s, PIONEER)
    assert "fig15_chi_hat.png" not in figures and "fig14_target_velocity.png" not in figures
    labels = [line.get_label() for line in figures["fig08_platform_commands.png"].axes[0].lines]
    assert "$v_c$ (kinematic)" not in labels and "$v_{ref}$ (to servos)" in labels
