"""The paper's figures, drawn from a run's logged signals (``signals.npz``).

Each function takes the signals as a mapping of arrays (the names of
:mod:`mmvs_drake.experiments.run`) and returns a matplotlib Figure;
:func:`save_all_figures` writes them as PNG files named after the paper's
figures. Nothing here simulates: plots can be redrawn from a saved run.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.legend_handler import HandlerTuple
from matplotlib.lines import Line2D

from mmvs_drake.experiments.metrics import centred_moving_mean, moving_mean_samples
from mmvs_drake.experiments.signals import missing_signals
from mmvs_drake.robot.description import Robot
from mmvs_drake.robot.kinematics import RobotKinematics

_FEATURE_LABELS = ("$u_1$", "$v_1$", "$v_2$")
_PLATFORM_UNITS = {"u": "u (m/s)", "v_y": "$v_y$ (m/s)", "ω": "ω (rad/s)"}
Z_EXAGGERATION = 2.5


def image_plane_figure(s: Mapping[str, np.ndarray], width_px=640, height_px=480) -> Figure:
    """Fig. 6: the markers' trajectories on the image plane with the desired features."""
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    f = s["features"]
    ax.plot(f[:, 0], f[:, 1], color="tab:red", lw=1.2, label="marker 1")
    ax.plot(f[:, 2], f[:, 3], color="tab:blue", lw=1.2, label="marker 2")
    first = np.flatnonzero(np.all(np.isfinite(f), axis=1))
    if first.size:
        k = first[0]
        ax.plot(f[k, [0, 2]], f[k, [1, 3]], "ko", mfc="none", label="initial")
    xi_d = s["xi_d"]
    ax.axhline(xi_d[1], color="tab:red", ls=":", lw=0.8)
    ax.axhline(xi_d[2], color="tab:blue", ls=":", lw=0.8)
    ax.axvline(xi_d[0], color="0.4", ls=":", lw=0.8)
    ax.plot([xi_d[0]], [xi_d[1]], "r*", ms=12, label="desired $u_1, v_1$")
    ax.plot([xi_d[0]], [xi_d[2]], "b*", ms=12, label="desired $v_2$")
    ax.set_xlim(-width_px / 2, width_px / 2)
    ax.set_ylim(height_px / 2, -height_px / 2)  # v down, as on the screen
    ax.set_xlabel("u (px)")
    ax.set_ylabel("v (px)")
    ax.set_title("Image feature trajectories")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def feature_error_figure(s: Mapping[str, np.ndarray]) -> Figure:
    """Figs. 7 and 11: the feature errors ξ̃ = ξd − ξ over time, measured (the camera's
    features) and, when logged, true (``features_true``, dashed)."""
    fig, ax = plt.subplots(figsize=(7, 3.6))
    err = s["xi_d"][None, :] - s["features"][:, [0, 1, 3]]
    for i in range(3):
        ax.plot(s["t"], err[:, i], lw=0.8, color=f"C{i}",
                label=f"$\\tilde{{\\xi}}$ {_FEATURE_LABELS[i]} (measured)")  # fmt: skip
    if "features_true" in s:  # the truth the run is judged on, over the noisy measurement
        true = s["xi_d"][None, :] - s["features_true"][:, [0, 1, 3]]
        for i in range(3):
            ax.plot(s["t"], true[:, i], lw=1.4, ls="--", color=f"C{i}",
                    label=f"$\\tilde{{\\xi}}$ {_FEATURE_LABELS[i]} (true)")  # fmt: skip
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("feature error (px)")
    ax.set_title("Time evolution of $\\tilde{\\xi}$")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    return fig


def platform_command_figure(s: Mapping[str, np.ndarray], robot: Robot) -> Figure:
    """Figs. 8 and 12: velocity commands to the platform (v_c when the controller offers
    it, v_ref with its centred 1 s mean, the chatter metric's reference,
    docs/paper.md#chatter-metric) and its velocity."""
    names = robot.velocity_names[: robot.num_platform_v]
    fig, axes = plt.subplots(len(names), 1, figsize=(7, 2.5 * len(names)), sharex=True)
    t = s["t"]
    mean = centred_moving_mean(s["v_ref"], moving_mean_samples(float(np.median(np.diff(t)))))
    for i, ax in enumerate(axes):
        # The three nearly coincide: v_c (when the controller offers it) as a wide light band
        # underneath, so that it shows around the thin v_ref and v drawn over it.
        if "v_c" in s:
            ax.plot(t, s["v_c"][:, i], label="$v_c$ (kinematic)", lw=3.5, alpha=0.5)
        ax.plot(t, s["v_ref"][:, i], label="$v_{ref}$ (to servos)", lw=0.6, alpha=0.8)
        ax.plot(t, mean[:, i], label="$v_{ref}$, 1 s mean", lw=1.0, color="k", ls=":")
        ax.plot(t, s["v"][:, i], label="$v$ (measured)", lw=0.7, ls="--")
        ax.set_ylabel(_PLATFORM_UNITS[names[i]])
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_title("Velocity commands to the mobile platform")
    axes[-1].set_xlabel("t (s)")
    return fig


def joint_command_figure(s: Mapping[str, np.ndarray], robot: Robot) -> Figure:
    """Figs. 9 and 13: joint velocity commands to the arm."""
    p = robot.num_platform_v
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for i in range(robot.num_arm_joints):
        ax.plot(s["t"], s["v_ref"][:, p + i], label=f"$\\dot\\theta_{{{i + 1}}}$ ref")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("rad/s")
    ax.set_title("Joint velocity commands to the robotic arm")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return fig


def _robot_points(kin: RobotKinematics, q: np.ndarray) -> dict[str, np.ndarray]:
    """World points of a stick drawing of the robot: platform outline and arm chain."""
    plant, robot = kin.plant, kin.robot
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    joints = [plant.GetJointByName(name) for name in robot.arm_joints]
    chain = [j.frame_on_parent().CalcPoseInWorld(context).translation() for j in joints]
    chain.append(
        plant.GetBodyByName(robot.description.camera_body).EvalPoseInWorld(context).translation()
    )
    camera = kin.X_WC(q)
    chain.append(camera.translation())
    x, y, psi = q[:3]
    c, sn = np.cos(psi), np.sin(psi)
    a0, b0 = robot.description.footprint_half_extents_m
    half = np.array([[a0, b0], [-a0, b0], [-a0, -b0], [a0, -b0]])
    z = float(chain[0][2])  # at the arm's base
    outline = np.array([[x + c * a - sn * b, y + sn * a + c * b, z] for a, b in half])
    return {
        "outline": np.vstack([outline, outline[:1]]),
        "chain": np.array(chain),
        "optical_axis": np.array(
            [camera.translation(), camera.translation() + 0.25 * camera.rotation().col(2)]
        ),
    }


def stroboscopic_figure(s: Mapping[str, np.ndarray], robot: Robot, instants: int = 5) -> Figure:
    """Fig. 10: robot and target at ``instants`` evenly spaced times, in 3-D."""
    kin = RobotKinematics(robot)
    fig = plt.figure(figsize=(8, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(s["q"][:, 0], s["q"][:, 1], 0 * s["q"][:, 0], color="tab:gray", lw=0.8)
    ax.plot(s["target_p"][:, 0], s["target_p"][:, 1], 0 * s["t"], color="tab:green", lw=0.8)
    colors = plt.cm.viridis(np.linspace(0, 0.9, instants))
    for color, k in zip(
        colors, np.linspace(0, len(s["t"]) - 1, instants).astype(int), strict=True
    ):
        pts = _robot_points(kin, s["q"][k])
        ax.plot(*pts["outline"].T, color=color)
        ax.plot(*pts["chain"].T, color=color, marker="o", ms=2)
        ax.plot(*pts["optical_axis"].T, color=color, ls="--", lw=0.8)
        m = s["p_WM"][k].reshape(2, 3)
        ax.plot([m[1, 0], m[1, 0]], [m[1, 1], m[1, 1]], [0, m[0, 2]], color=color, lw=1.5)
        ax.scatter(m[:, 0], m[:, 1], m[:, 2], c=["red", "blue"], s=12)
        ax.text(*pts["chain"][-1], f"{s['t'][k]:.0f} s", fontsize=7)
    if "obstacle" in s and np.all(np.isfinite(s["obstacle"])):
        cx, cy, r, h = s["obstacle"]
        a = np.linspace(0, 2 * np.pi, 40)
        for z in (0.0, h):
            ax.plot(cx + r * np.cos(a), cy + r * np.sin(a), z + 0 * a, color="tab:orange")
        for b in np.linspace(0, 2 * np.pi, 8, endpoint=False):
            x, y = cx + r * np.cos(b), cy + r * np.sin(b)
            ax.plot([x, x], [y, y], [0.0, h], color="tab:orange", lw=0.8)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(f"Mobile manipulator and target (stroboscopic; z ×{Z_EXAGGERATION:g})")
    _stroboscopic_legend(s, colors, ax)
    ax.view_init(elev=28, azim=-75)
    _equal_aspect(ax, np.vstack([s["q"][:, :2], s["target_p"][:, :2]]))
    return fig


def _stroboscopic_legend(s: Mapping[str, np.ndarray], colors: np.ndarray, ax) -> None:
    """A legend on ``ax`` naming what :func:`stroboscopic_figure` draws (colour: the instant)."""
    mid = colors[len(colors) // 2]
    markers = [Line2D([], [], color=c, marker="o", ms=4, ls="none") for c in ("red", "blue")]
    entries = [
        (Line2D([], [], color=mid, marker="o", ms=2), "robot: platform, arm, camera"),
        (Line2D([], [], color=mid, ls="--", lw=0.8), "camera's optical axis"),
        ((Line2D([], [], color=mid, lw=1.5), *markers), "target: mast, markers 1 (red), 2 (blue)"),
        (Line2D([], [], color="tab:gray", lw=0.8), "robot's path"),
        (Line2D([], [], color="tab:green", lw=0.8), "target's path"),
    ]
    if "obstacle" in s and np.all(np.isfinite(s["obstacle"])):
        entries.append((Line2D([], [], color="tab:orange"), "obstacle"))
    entries.append((Line2D([], [], ls="none"), "colour: the instant (labelled in s)"))
    handles, labels = zip(*entries, strict=True)
    ax.legend(
        handles,
        labels,
        handler_map={tuple: HandlerTuple(ndivide=None)},
        loc="upper left",
        fontsize=7,
    )


def _equal_aspect(ax, xy: np.ndarray) -> None:
    lo, hi = np.nanmin(xy, axis=0), np.nanmax(xy, axis=0)
    center, half = (lo + hi) / 2, max(np.max(hi - lo) / 2, 0.6)
    ax.set_xlim(center[0] - half, center[0] + half)
    ax.set_ylim(center[1] - half, center[1] + half)
    z_top = 1.2
    ax.set_zlim(0, z_top)
    ax.set_zticks([0.0, 0.5, 1.0])
    # Equal scales on x and y; z exaggerated Z_EXAGGERATION times so the arm is readable.
    ax.set_box_aspect((1.0, 1.0, max(Z_EXAGGERATION * z_top / (2 * half), 0.2)))


def target_velocity_figure(s: Mapping[str, np.ndarray]) -> Figure:
    """Fig. 14: estimated versus true target velocity (W)."""
    fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for i, (ax, name) in enumerate(zip(axes, ("x", "y"), strict=True)):
        ax.plot(s["t"], s["target_v"][:, i], label="true", color="k", lw=1.0)
        ax.plot(s["t"], s["target_v_hat"][:, i], label="α-β estimate", lw=0.9)
        ax.set_ylabel(f"$\\dot p_{name}$ (m/s)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_title("Estimation of the object's velocity")
    axes[-1].set_xlabel("t (s)")
    return fig


def chi_hat_figure(s: Mapping[str, np.ndarray]) -> Figure:
    """Fig. 15: the parameter estimate χ̂ over time (and the true χ when known)."""
    fig, ax = plt.subplots(figsize=(7, 3.8))
    chi = s["chi_hat"]
    # More than the default cycle's 10 colours (an omnidirectional χ has 11): tab20's.
    colors = plt.cm.tab20(np.linspace(0, 1, 20))[: chi.shape[1]] if chi.shape[1] > 10 else None
    for i in range(chi.shape[1]):
        style = {"color": colors[i]} if colors is not None else {}
        label = f"$\\hat\\chi_{{{i + 1}}}$"
        (line,) = ax.plot(s["t"], chi[:, i], label=label, **style)
        if "chi_true" in s and i < len(s["chi_true"]):
            ax.axhline(s["chi_true"][i], color=line.get_color(), ls=":", lw=0.8)
    handles, _ = ax.get_legend_handles_labels()
    if "chi_true" in s:
        handles.append(
            Line2D([], [], color="0.3", ls=":", lw=0.8, label="χ of the plant (dotted)")
        )
    ax.set_xlabel("t (s)")
    ax.set_ylabel("$\\hat\\chi_i$ (SI; each $\\theta_i$ its own unit)")
    ax.set_title("Evolution of the adaptive parameters $\\hat\\chi$")
    ax.legend(handles=handles, fontsize=7, ncol=4)
    ax.grid(alpha=0.3)
    return fig


FIGURES = {
    "fig06_image_plane.png": image_plane_figure,
    "fig07_feature_errors.png": feature_error_figure,
    "fig08_platform_commands.png": platform_command_figure,
    "fig09_joint_commands.png": joint_command_figure,
    "fig10_stroboscopic.png": stroboscopic_figure,
    "fig14_target_velocity.png": target_velocity_figure,
    "fig15_chi_hat.png": chi_hat_figure,
}


#: The figures drawn for a robot (sized by it): they take ``robot=``.
_ROBOT_FIGURES = (platform_command_figure, joint_command_figure, stroboscopic_figure)

#: The paper's number of each figure a shipped experiment draws (Experiment I: Figs. 6–9;
#: Experiment II: Figs. 10–15, its feature errors and commands being Figs. 11–13).
PAPER_FIGURES = {
    "experiment1": {
        "fig06_image_plane.png": 6,
        "fig07_feature_errors.png": 7,
        "fig08_platform_commands.png": 8,
        "fig09_joint_commands.png": 9,
    },
    "experiment2": {
        "fig07_feature_errors.png": 11,
        "fig08_platform_commands.png": 12,
        "fig09_joint_commands.png": 13,
        "fig10_stroboscopic.png": 10,
        "fig14_target_velocity.png": 14,
        "fig15_chi_hat.png": 15,
    },
}


def draw_figures(
    s: Mapping[str, np.ndarray], robot: Robot, scenario: str | None = None
) -> dict[str, Figure]:
    """Every figure of :data:`FIGURES` that ``s`` has the signals for
    (:func:`~mmvs_drake.experiments.signals.missing_signals` names the others), by file
    name, for ``robot``; for a shipped experiment's ``scenario`` (its name) each title
    names the paper's figure it corresponds to (:data:`PAPER_FIGURES`)."""
    numbers = PAPER_FIGURES.get(scenario or "", {})
    skipped = missing_signals(s)
    figures = {}
    for name, make in FIGURES.items():
        if name in skipped:
            continue
        fig = make(s, robot=robot) if make in _ROBOT_FIGURES else make(s)
        if name in numbers:
            ax = fig.axes[0]
            ax.set_title(f"{ax.get_title()} — the paper's Fig. {numbers[name]}")
        figures[name] = fig
    return figures


def save_all_figures(
    s: Mapping[str, np.ndarray], out_dir: Path, robot: Robot, scenario: str | None = None
) -> list[Path]:
    """Draws the figures of :func:`draw_figures` into ``out_dir``; returns the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in draw_figures(s, robot, scenario).items():
        path = out_dir / name
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths
