"""A tag's pose from its four corners: both IPPE solutions, a disambiguation, pose flips.

A planar square seen in perspective has two poses that explain its image almost equally
well when it is small or seen nearly face-on: the "pose flip" of ViSP's issues #668 and
#1039, the tag's tilt mirrored about the line of sight. ``cv2.solvePnPGeneric`` with
``SOLVEPNP_IPPE_SQUARE`` returns both (Collins & Bartoli, "Infinitesimal Plane-Based Pose
Estimation", IJCV 2014), sorted by their reprojection error (:func:`ippe_solutions`).

:func:`disambiguate` picks one, frame after frame:

- ``none``: the one of lowest reprojection error, IPPE's first (what ``cv2.solvePnP``
  alone returns);
- ``continuity``: the two solutions are followed as two branches, each frame's solution
  joining the branch whose rotation it is nearest (temporal continuity: the prediction of
  a pose is the last one), and each branch keeps a running mean of its squared
  reprojection error over about ``memory_frames`` frames; the estimate is the branch of
  lower mean. A single noisy frame in which the wrong solution fits better no longer
  flips the estimate, and the right branch wins as soon as the evidence says so (a
  frame in which the wrong one fits badly counts heavily), so a wrong start does not
  stick as it does with "nearest to the last estimate" alone.

A **pose flip** (:func:`is_flip`) is a frame whose chosen rotation is more than
``FLIP_ERROR_DEG`` = 30° from the truth while the other solution is within
``FLIP_OTHER_DEG`` = 5° of it: the estimate took the wrong one of the two.

Frames: the tag's frame G is :mod:`~mmvs_drake.vision.markers`'s (OpenCV's marker frame);
corners are in the ideal camera (features, px from the principal point, focal f), so the
camera matrix of the solve is ``diag(f, f, 1)`` with no distortion.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mmvs_drake.vision.markers import tag_corners_G

#: A flip: the chosen rotation this far from the truth (deg) …
FLIP_ERROR_DEG = 30.0
#: … while the other solution is within this (deg).
FLIP_OTHER_DEG = 5.0
#: The disambiguation rules of :func:`disambiguate`.
DISAMBIGUATIONS = ("none", "continuity")


@dataclass(frozen=True)
class PoseSolution:
    """One pose of the tag frame G in the camera frame C: ``R_CG`` (3×3), ``p_CG`` (3, m),
    and its reprojection error (px, RMS over the four corners)."""

    R_CG: np.ndarray
    p_CG: np.ndarray
    error_px: float


def ippe_solutions(corners_px: np.ndarray, size_m: float, f_px: float) -> list[PoseSolution]:
    """Both IPPE poses of a square tag of side ``size_m`` from its corners (4, 2; ideal
    camera, px, in :func:`~mmvs_drake.vision.markers.tag_corners_G`'s order), lowest
    reprojection error first; [] if the corners are not finite or the solve fails."""
    import cv2

    image = np.asarray(corners_px, dtype=np.float64).reshape(4, 1, 2)
    if not np.all(np.isfinite(image)):
        return []
    K = np.diag([float(f_px), float(f_px), 1.0])
    try:
        count, rvecs, tvecs, errors = cv2.solvePnPGeneric(
            tag_corners_G(size_m).reshape(4, 1, 3),
            image,
            K,
            None,
            flags=cv2.SOLVEPNP_IPPE_SQUARE,
        )
    except cv2.error:
        return []
    out = []
    for k in range(int(count)):
        R, _ = cv2.Rodrigues(rvecs[k])
        out.append(PoseSolution(R, np.asarray(tvecs[k], dtype=float).reshape(3),
                                float(np.asarray(errors).reshape(-1)[k])))  # fmt: skip
    return sorted(out, key=lambda s: s.error_px)


def rotation_angle_deg(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """The angle (deg) of the rotation between R_a and R_b: ``acos((tr(R_aᵀ R_b) − 1)/2)``."""
    c = 0.5 * (float(np.trace(np.asarray(R_a).T @ np.asarray(R_b))) - 1.0)
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


@dataclass
class Disambiguation:
    """The state of the ``continuity`` rule between frames: the chosen branch's last
    rotation (None before the first frame or after a frame without a tag) and the
    running means of the two branches' squared reprojection errors (chosen, other; px²)."""

    R_CG: np.ndarray | None = None
    evidence: tuple[float, float] = (0.0, 0.0)


def disambiguate(
    solutions: list[PoseSolution],
    state: Disambiguation,
    rule: str = "continuity",
    memory_frames: float = 10.0,
) -> tuple[int, Disambiguation]:
    """The index of the solution ``rule`` picks this frame (−1: none) and the next state
    (see the module docstring)."""
    if rule not in DISAMBIGUATIONS:
        raise ValueError(f"disambiguation must be one of {DISAMBIGUATIONS}, got {rule!r}")
    if not solutions:
        return -1, Disambiguation()
    errors = [s.error_px**2 for s in solutions[:2]]
    if rule == "none" or state.R_CG is None:
        return 0, Disambiguation(solutions[0].R_CG, (errors[0], errors[-1]))
    if len(solutions) == 1:
        return 0, Disambiguation(solutions[0].R_CG, state.evidence)
    near = [rotation_angle_deg(state.R_CG, s.R_CG) for s in solutions[:2]]
    a = int(np.argmin(near))  # the chosen branch's solution this frame
    alpha = 1.0 / max(float(memory_frames), 1.0)
    chosen = (1.0 - alpha) * state.evidence[0] + alpha * errors[a]
    other = (1.0 - alpha) * state.evidence[1] + alpha * errors[1 - a]
    if other < chosen:  # the other branch explains the images better: take it
        a, chosen, other = 1 - a, other, chosen
    return a, Disambiguation(solutions[a].R_CG, (chosen, other))


def is_flip(R_chosen: np.ndarray, R_other: np.ndarray, R_true: np.ndarray) -> bool:
    """Whether the chosen rotation is a flip: more than ``FLIP_ERROR_DEG`` from the truth
    while the other solution is within ``FLIP_OTHER_DEG`` of it."""
    return (
        rotation_angle_deg(R_chosen, R_true) > FLIP_ERROR_DEG
        and rotation_angle_deg(R_other, R_true) < FLIP_OTHER_DEG
    )


def count_flips(solutions_R: np.ndarray, choices: np.ndarray, true_R: np.ndarray) -> int:
    """The flipped frames of a sequence.

    Parameters
    ----------
    solutions_R : (N, 2, 3, 3) the two solutions' rotations per frame (NaN: none).
    choices : (N,) the index chosen per frame (0 or 1; other values: no estimate).
    true_R : (N, 3, 3) the true rotations.
    """
    flips = 0
    for sol, choice, truth in zip(solutions_R, choices, true_R, strict=True):
        if choice not in (0, 1) or not np.all(np.isfinite(sol)) or not np.all(np.isfinite(truth)):
            continue
        flips += is_flip(sol[int(choice)], sol[1 - int(choice)], truth)
    return int(flips)


def theta_u(R: np.ndarray) -> np.ndarray:
    """The axis-angle vector θu (3,) of a rotation R (θ in [0, π])."""
    import cv2

    vector, _ = cv2.Rodrigues(np.asarray(R, dtype=np.float64))
    return vector.reshape(3)


def theta_u_jacobian(theta_u_vec: np.ndarray) -> np.ndarray:
    """``L_θu`` (3×3) with ``d(θu)/dt = L_θu ω`` for the rotation error ``c*R_c`` (the
    current camera frame in the desired one) and the camera's angular velocity ω in the
    current frame C, where ``d(c*R_c)/dt = c*R_c [ω]×``: the inverse right Jacobian of
    SO(3), ``I + (θ/2)[u]× + (1 − sinc θ / sinc²(θ/2))[u]×²`` (C&H 2006 print the linear
    term with the other sign, for the other side's ω; finite differences of this one are
    tests/test_real_vision.py's). ``L_θu θu = θu`` either way."""
    tu = np.asarray(theta_u_vec, dtype=float).reshape(3)
    theta = float(np.linalg.norm(tu))
    if theta < 1e-9:
        return np.eye(3)
    u = tu / theta
    ux = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    sinc = lambda x: np.sinc(x / np.pi)  # noqa: E731 (sin x / x)
    return np.eye(3) + 0.5 * theta * ux + (1.0 - sinc(theta) / sinc(0.5 * theta) ** 2) * ux @ ux
