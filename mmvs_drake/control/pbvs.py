"""A position-based baseline: classic PBVS on a tag's pose estimated by IPPE.

The law (Chaumette & Hutchinson, "Visual servo control, Part I", IEEE RAM 2006, §V,
with s = (ᶜt_o, θu)): the error of the tag's pose in the camera,

    e = [ᶜt_G − ᶜ*t_G ; θu(c*R_c)],     c*R_c = R*_CG · R_CGᵀ,

is driven to zero exponentially, ė = −λ e, through its interaction matrix

    L_e = [[−I, [ᶜt_G]×], [0, L_θu]]    (ė = L_e [v_C; ω_C], the camera's twist in C),

and the robot's camera Jacobian: ``v = −λ (L_e M)⁺ e`` with
``M = blkdiag(R_CW, R_CW)·J_g(q)``, a damped least-squares solve (the robot has fewer
velocities than the camera's six: what it cannot do is left). For a camera free in 6 DOF
this is C&H's ``v_C = −λ((ᶜ*t − ᶜt) + [ᶜt]× θu)``, ``ω_C = −λ θu``. The rotation's rows
weigh ``rotation_weight`` (m/rad) against the position's in the least squares: 0 servos the
tag's position alone.

The desired pose comes from the task's ``ξ_d = [u1, v1, v2]``: the tag faces the camera
upright (``R*_CG = diag(1, −1, −1)``) at the depth ``z* = f·Δh/(v2 − v1)`` where the two
tags' centres are Δh apart, its centre on the ray of its desired pixel (marker 1's
``(u1, v1)``, marker 2's ``(u1, v2)``), so reaching it gives ξ = ξ_d.

The pose is the tag's (``tag``: 1 upper, 2 lower) from its four corners
(``tag_corners_px``): both IPPE solutions (:func:`~mmvs_drake.vision.pose.ippe_solutions`),
one chosen by ``disambiguation`` (``none`` or ``continuity``,
:func:`~mmvs_drake.vision.pose.disambiguate`). While the tag is not seen the robot
stops (v_ref = 0). The command is bounded by the robot's velocity limits (scaled as a
whole) and sent to its servos as v_ref (no dynamic compensation).

Its signal ``pose_estimate`` (27) logs, per frame, ``[frame time (s), tag (1|2), choice
(0|1), R_CG (9) and p_CG (3) of solution 0, then of solution 1]`` (NaN where none): the
metrics count its pose flips against the truth ``tag_poses_true``.
"""

# No `from __future__ import annotations`: yaml_load_typed reads field types at run time.
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from mmvs_drake.control.interface import Controller, StationInfo
from mmvs_drake.vision.markers import is_tag
from mmvs_drake.vision.pose import (
    DISAMBIGUATIONS,
    Disambiguation,
    PoseSolution,
    disambiguate,
    ippe_solutions,
    theta_u,
    theta_u_jacobian,
)

#: The desired rotation of the tag frame G in C: facing the camera, upright.
R_CG_DESIRED = np.diag([1.0, -1.0, -1.0])
#: Entries of the ``pose_estimate`` signal.
POSE_ESTIMATE_SIZE = 27


@dataclass
class PbvsConfig:
    """The PBVS controller's parameters.

    Attributes
    ----------
    gain : λ (1/s), the error's exponential rate.
    tag : whose pose is servoed: 1 (upper) or 2 (lower).
    rotation_weight : the weight (m/rad) of the rotation error's rows against the
        position's (0: the tag's position alone).
    disambiguation : ``continuity`` (the two IPPE solutions followed as branches, the
        one of lower mean reprojection error over ``memory_frames``) or ``none`` (the
        lowest reprojection error of each frame).
    memory_frames : the frames over which ``continuity`` averages (>= 1).
    damping : λ_d² of the damped least squares (the rows' units: m/s and rad/s).

    The defaults are our choice, tuned on Experiment II with tags (docs/vision.md#pbvs):
    a small tag's rotation is noisy (10–30° at 2 m with 0.5 px of corner noise), so it
    weighs 0.3 m/rad, and the damping keeps the arm off its singular directions.
    """

    gain: float = 1.0
    tag: int = 1
    rotation_weight: float = 0.3
    disambiguation: str = "continuity"
    memory_frames: float = 10.0
    damping: float = 1e-2

    def validate(self) -> None:
        if not (np.isfinite(self.gain) and self.gain > 0):
            raise ValueError(f"gain must be > 0, got {self.gain!r}")
        if self.tag not in (1, 2) or isinstance(self.tag, bool):
            raise ValueError(f"tag must be 1 or 2, got {self.tag!r}")
        if not (np.isfinite(self.rotation_weight) and self.rotation_weight >= 0):
            raise ValueError(f"rotation_weight must be >= 0, got {self.rotation_weight!r}")
        if self.disambiguation not in DISAMBIGUATIONS:
            raise ValueError(
                f"disambiguation must be one of {list(DISAMBIGUATIONS)}, "
                f"got {self.disambiguation!r}"
            )
        if not (np.isfinite(self.memory_frames) and self.memory_frames >= 1):
            raise ValueError(f"memory_frames must be >= 1, got {self.memory_frames!r}")
        if not (np.isfinite(self.damping) and self.damping >= 0):
            raise ValueError(f"damping must be >= 0, got {self.damping!r}")


def desired_tag_position(xi_d_px: np.ndarray, f_px: float, separation_m: float, tag: int):
    """ᶜ*t_G (3, m): the desired position of tag ``tag``'s centre in C (module docstring)."""
    u1, v1, v2 = (float(x) for x in xi_d_px)
    if not v2 - v1 > 0:
        raise ValueError(f"xi_d_px must have v2 > v1 (marker 2 below marker 1), got {xi_d_px}")
    depth = f_px * separation_m / (v2 - v1)
    v = v1 if tag == 1 else v2
    return depth * np.array([u1 / f_px, v / f_px, 1.0])


def pose_error(R_CG: np.ndarray, p_CG: np.ndarray, p_CG_desired: np.ndarray) -> np.ndarray:
    """e (6) = [ᶜt − ᶜ*t ; θu(R* Rᵀ)]: the pose error of the module docstring."""
    return np.concatenate([p_CG - p_CG_desired, theta_u(R_CG_DESIRED @ np.asarray(R_CG).T)])


def interaction_matrix(p_CG: np.ndarray, error: np.ndarray) -> np.ndarray:
    """L_e (6×6) of :func:`pose_error`: ``[[−I, [ᶜt]×], [0, L_θu]]``."""
    x, y, z = np.asarray(p_CG, dtype=float)
    skew = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    L = np.zeros((6, 6))
    L[:3, :3] = -np.eye(3)
    L[:3, 3:] = skew
    L[3:, 3:] = theta_u_jacobian(error[3:])
    return L


def pbvs_command(
    error: np.ndarray,
    L_e: np.ndarray,
    R_CW: np.ndarray,
    J_g: np.ndarray,
    gain: float,
    damping: float,
    velocity_limits: np.ndarray,
    rotation_weight: float = 1.0,
) -> np.ndarray:
    """v (num_v) = −λ (W L_e M)⁺ W e by damped least squares, scaled into the velocity
    limits; ``W = diag(1, 1, 1, w, w, w)``, w = ``rotation_weight`` (0: the position's three
    rows alone).

    ``M = blkdiag(R_CW, R_CW)·J_g`` maps the robot's velocities to the camera's twist in C.
    """
    R = np.asarray(R_CW, dtype=float)
    J_g = np.asarray(J_g, dtype=float)
    M = np.vstack([R @ J_g[:3], R @ J_g[3:]])
    weights = np.array([1.0, 1.0, 1.0, *([rotation_weight] * 3)])
    A, e = weights[:, None] * (L_e @ M), weights * np.asarray(error, dtype=float)
    if rotation_weight == 0:
        A, e = A[:3], e[:3]
    v = -gain * A.T @ np.linalg.solve(A @ A.T + damping * np.eye(len(e)), e)
    limits = np.asarray(velocity_limits, dtype=float)
    scale = float(np.min(limits / np.maximum(np.abs(v), 1e-12)))
    return v * min(1.0, scale)


def pose_estimate_row(
    frame_time_s: float, tag: int, choice: int, solutions: list[PoseSolution]
) -> np.ndarray:
    """The ``pose_estimate`` signal's row (27) of one frame (see the module docstring)."""
    row = np.full(POSE_ESTIMATE_SIZE, np.nan)
    row[0], row[1] = frame_time_s, tag
    row[2] = choice if choice >= 0 else np.nan
    for k, solution in enumerate(solutions[:2]):
        row[3 + 12 * k : 3 + 12 * k + 9] = solution.R_CG.reshape(-1)
        row[12 + 12 * k : 15 + 12 * k] = solution.p_CG
    return row


class PbvsSystem(LeafSystem):
    """The PBVS law of the module docstring, once per frame after it arrives.

    Inputs ``q``, ``tag_corners_px``, ``valid``, ``frame_index``; outputs ``v_ref``
    (num_v), ``pose_estimate`` (27), ``pose_error`` (6: [m, m, m, rad, rad, rad]),
    ``stopped`` (1).
    """

    def __init__(self, config: PbvsConfig, station: StationInfo):
        super().__init__()
        config.validate()
        self.config, self.station = config, station
        robot, timing = station.robot, station.timing
        self._size = float(station.markers.size_m)
        self._f = float(station.camera.focal_px)
        self._target = desired_tag_position(
            station.xi_d_px, self._f, station.marker_separation_m, config.tag
        )
        self._q = self.DeclareVectorInputPort("q", robot.num_q)
        self._corners = self.DeclareVectorInputPort("tag_corners_px", 16)
        self._valid = self.DeclareVectorInputPort("valid", 2)
        self._frame = self.DeclareVectorInputPort("frame_index", 1)
        self._v_ref = self.DeclareDiscreteState(robot.num_v)
        self._estimate = self.DeclareDiscreteState(np.full(POSE_ESTIMATE_SIZE, np.nan))
        self._error = self.DeclareDiscreteState(np.full(6, np.nan))
        self._stopped = self.DeclareDiscreteState(np.ones(1))
        self._previous = self.DeclareDiscreteState(np.full(11, np.nan))  # R (9), evidence
        self.DeclareStateOutputPort("v_ref", self._v_ref)
        self.DeclareStateOutputPort("pose_estimate", self._estimate)
        self.DeclareStateOutputPort("pose_error", self._error)
        self.DeclareStateOutputPort("stopped", self._stopped)
        offset = timing.offset_s("kinematic_controller")
        self.DeclarePeriodicDiscreteUpdateEvent(timing.frame_period_s, offset, self._update)

    def _update(self, context: Context, state: DiscreteValues) -> None:
        c, s, k = self.config, self.station, self.config.tag - 1
        frame = float(self._frame.Eval(context)[0])
        corners = self._corners.Eval(context).reshape(2, 4, 2)[k]
        seen = self._valid.Eval(context)[k] > 0.5 and frame >= 0
        solutions = ippe_solutions(corners, self._size, self._f) if seen else []
        kept = context.get_discrete_state(self._previous).get_value()
        previous = Disambiguation(
            kept[:9].reshape(3, 3) if np.all(np.isfinite(kept[:9])) else None,
            (float(kept[9]), float(kept[10])),
        )
        choice, previous = disambiguate(solutions, previous, c.disambiguation, c.memory_frames)
        if choice < 0:
            state.set_value(self._v_ref, np.zeros(s.robot.num_v))
            state.set_value(self._stopped, np.ones(1))
            state.set_value(self._previous, np.full(11, np.nan))
            state.set_value(self._error, np.full(6, np.nan))
            return
        best = solutions[choice]
        error = pose_error(best.R_CG, best.p_CG, self._target)
        q = self._q.Eval(context)
        R_CW = s.kinematics.X_WC(q).rotation().inverse().matrix()
        v = pbvs_command(
            error,
            interaction_matrix(best.p_CG, error),
            R_CW,
            s.kinematics.camera_jacobian(q),
            c.gain,
            c.damping,
            s.limits.velocity,
            c.rotation_weight,
        )
        frame_time = s.camera.frame_time_s(int(frame))
        state.set_value(self._v_ref, v)
        state.set_value(self._stopped, np.zeros(1))
        state.set_value(self._previous, np.array([*best.R_CG.reshape(-1), *previous.evidence]))
        state.set_value(self._error, error)
        state.set_value(self._estimate, pose_estimate_row(frame_time, c.tag, choice, solutions))


class PbvsController(Controller):
    """Classic position-based visual servoing on a tag's IPPE pose (a baseline)."""

    Config = PbvsConfig
    description = "classic PBVS on a tag's IPPE pose, -λ (L_e M)⁺ e (a baseline; tags only)"
    signals: ClassVar = {
        "pose_estimate": "pose_estimate",
        "pose_error": "pose_error",
        "stopped": "stopped",
    }
    variants: ClassVar = {"continuity": {"disambiguation": "continuity"},
                          "lowest_error": {"disambiguation": "none"}}  # fmt: skip

    @classmethod
    def label(cls, name: str, config: PbvsConfig) -> str:
        """``pbvs+continuity`` or ``pbvs+lowest_error`` (its disambiguation)."""
        rule = "continuity" if config.disambiguation == "continuity" else "lowest_error"
        return f"{name.partition('+')[0]}+{rule}"

    def make_system(self) -> PbvsSystem:
        if not is_tag(self.station.markers):
            raise ValueError(
                "controller pbvs estimates a tag's pose: it needs a target with tags "
                "(--set target.markers=apriltag or aruco)"
            )
        return PbvsSystem(self.config, self.station)
