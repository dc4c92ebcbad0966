"""Pose flips of a tag per minute, with and without the disambiguation.

``mmvs bench flips [--distances 1 2 3] [--noise 0.5 1.0] [--seconds 60]
[--calibration NAME] [--size 0.12] [--sweep-deg 40] [--seed 0]``

A one-minute run per case, in the camera's own pipeline: a tag of ``--size`` (m) stands
on the optical axis at each distance, turning about its vertical axis, its yaw sweeping
±``--sweep-deg`` (a period of 20 s: from face-on to oblique and back, the poses a follower
sees as its target turns), 10° of pitch towards the camera; each frame (25 fps) the
geometric camera's tag model gives its corners (``camera.geometric_tag_frame``: through
the lens, pixel noise of each ``--noise`` (px) per corner, undistorted into the ideal
camera), IPPE gives both poses (``vision.pose.ippe_solutions``) and each rule picks one
(``vision.pose.disambiguate``: ``none``, the lowest reprojection error, and
``continuity``). A frame is a flip when the chosen rotation is more than 30° from the
truth while the other solution is within 5° of it (``vision.pose.is_flip``).

Printed: per distance and noise, the tag's image size, flips per minute for each rule,
and the median rotation error of the chosen pose. Seeded (``--seed``): the same figures
every run.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mmvs_drake.vision.camera import CameraParams, geometric_tag_frame
from mmvs_drake.vision.markers import tag_corners_G
from mmvs_drake.vision.pose import (
    Disambiguation,
    disambiguate,
    ippe_solutions,
    is_flip,
    rotation_angle_deg,
)

#: The frame rate of the runs (the scenarios' camera).
FPS = 25.0
#: The period (s) of the yaw sweep and the tag's pitch towards the camera (deg).
SWEEP_PERIOD_S, PITCH_DEG = 20.0, 10.0


def _rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def tag_rotation(t_s: float, sweep_deg: float) -> np.ndarray:
    """R_CG at time t: facing the camera (``diag(1, −1, −1)``), yawed about the camera's
    vertical (y) by ``sweep_deg·sin(2π t / SWEEP_PERIOD_S)`` and pitched by ``PITCH_DEG``."""
    yaw = np.radians(sweep_deg) * np.sin(2.0 * np.pi * t_s / SWEEP_PERIOD_S)
    facing = np.diag([1.0, -1.0, -1.0])
    return _rot_y(yaw) @ _rot_x(np.radians(PITCH_DEG)) @ facing


@dataclass
class FlipCase:
    """One run's figures: flips per minute by rule, its frames, the tag's side (px) and
    the median rotation error (deg) of each rule's choice."""

    distance_m: float
    noise_px: float
    side_px: float
    frames: int
    flips_per_min: dict[str, float]
    median_error_deg: dict[str, float]


def flip_run(
    distance_m: float,
    noise_px: float,
    seconds: float = 60.0,
    size_m: float = 0.12,
    sweep_deg: float = 40.0,
    calibration: str = "",
    seed: int = 0,
) -> FlipCase:
    """The flips of one run (see the module docstring)."""
    camera = CameraParams(
        noise_std_px=noise_px, rate_hz=FPS, seed=seed, calibration=calibration, min_depth_m=0.05
    )
    corners_G = tag_corners_G(size_m)
    p_CG = np.array([0.0, 0.0, distance_m])
    rules = ("none", "continuity")
    states = {rule: Disambiguation() for rule in rules}
    flips = dict.fromkeys(rules, 0)
    errors: dict[str, list[float]] = {rule: [] for rule in rules}
    frames, sides = 0, []
    for k in range(round(seconds * FPS)):
        R_CG = tag_rotation(k / FPS, sweep_deg)
        corners_C = p_CG + corners_G @ R_CG.T
        # Both tags of the station's camera model; the second far off to the side, unseen.
        both = np.stack([corners_C, corners_C + np.array([100.0, 0.0, 0.0])])
        _, valid, corners_px = geometric_tag_frame(np.eye(3), np.zeros(3), both, camera, k)
        if valid[0] < 0.5:
            for rule in rules:
                states[rule] = Disambiguation()
            continue
        image = corners_px[:8].reshape(4, 2)
        sides.append(float(np.mean(np.linalg.norm(image - np.roll(image, -1, 0), axis=1))))
        solutions = ippe_solutions(image, size_m, camera.focal_px)
        if len(solutions) < 2:
            continue
        frames += 1
        for rule in rules:
            choice, states[rule] = disambiguate(solutions, states[rule], rule)
            chosen, other = solutions[choice].R_CG, solutions[1 - choice].R_CG
            flips[rule] += is_flip(chosen, other, R_CG)
            errors[rule].append(rotation_angle_deg(chosen, R_CG))
    minutes = seconds / 60.0
    return FlipCase(
        distance_m,
        noise_px,
        float(np.median(sides)) if sides else float("nan"),
        frames,
        {rule: flips[rule] / minutes for rule in rules},
        {rule: float(np.median(errors[rule])) if errors[rule] else np.nan for rule in rules},
    )


def flip_table(cases: Sequence[FlipCase]) -> str:
    """The Markdown table of the cases."""
    lines = [
        "| distance (m) | tag side (px) | noise (px) | flips/min, lowest error | "
        "flips/min, continuity | median rotation error (deg), lowest error / continuity |",
        "|---|---|---|---|---|---|",
    ]
    for c in cases:
        lines.append(
            f"| {c.distance_m:g} | {c.side_px:.0f} | {c.noise_px:g} | "
            f"{c.flips_per_min['none']:.1f} | {c.flips_per_min['continuity']:.1f} | "
            f"{c.median_error_deg['none']:.1f} / {c.median_error_deg['continuity']:.1f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--distances", type=float, nargs="+", default=[1.0, 2.0, 3.0])
    parser.add_argument("--noise", type=float, nargs="+", default=[0.5, 1.0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--size", type=float, default=0.12, help="tag side (m)")
    parser.add_argument("--sweep-deg", type=float, default=40.0)
    parser.add_argument("--calibration", default="", help="the camera's calibration file")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    cases = [
        flip_run(d, n, args.seconds, args.size, args.sweep_deg, args.calibration, args.seed)
        for d in args.distances
        for n in args.noise
    ]
    lens = args.calibration or "ideal pinhole (f = 550 px)"
    print(
        f"pose flips of a {args.size:g} m tag (its yaw sweeping ±{args.sweep_deg:g}°, "
        f"{args.seconds:g} s at {FPS:g} fps per case; camera: {lens}):\n"
    )
    print(flip_table(cases))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
