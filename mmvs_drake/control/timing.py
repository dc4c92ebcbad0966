"""When each discrete block of the loop updates: one object, derived once.

Every controller-side block of the loop is discrete. Drake's discrete updates
at one instant all read the state from before that instant, so a block that
updated at the same instant as the camera would process the *previous*
frame. The blocks are therefore staggered after each frame by one *stage*,
one step of the plant (the multibody plant's ``time_step``)::

    stage  block                         update at (k = 0, 1, …; T = frame period)
    0      camera (capture)              t_c + k·T              (t_c: capture offset)
    1      α-β estimator                 t_c + k·T + 1·h
    2      range sensor                  t_c + k·T + 2·h
    3      obstacle avoidance            t_c + k·T + 3·h
    4      kinematic controller          t_c + k·T + 4·h
    5      adaptive compensator          its own period, first sample at t_c + 5·h (mod period)
    −1     target pose hold              one stage before each capture (rendered camera;
                                         at the capture with a geometric one)

So each block reads what its upstream block produced for the same frame, and
the controller's v_c of frame k is out 4·h after the capture. The frame
period must hold more than six stages. When it is a whole number of plant
steps (25 Hz and 2 ms in the shipped scenarios) every event falls on a plant
step, which keeps the simulation fast; any other rate (30 fps) works too, with
more events per second. :class:`LoopTiming` is the single source of these times: the station
and the controller read every rate and offset from it, and
``docs/architecture.md`` describes the same table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mmvs_drake.checks import require_nonnegative, require_positive

#: The staged blocks, in the order of their stage index.
STAGES = (
    "camera",
    "alpha_beta_estimator",
    "range_sensor",
    "obstacle_avoidance",
    "kinematic_controller",
    "adaptive_compensator",
)


def _wrap(t: float, period: float) -> float:
    """``t`` modulo ``period``, rounded to the nanosecond (an offset in [0, period))."""
    wrapped = float(np.round(np.mod(np.round(t, 9), period), 9))
    return 0.0 if wrapped >= period - 1e-12 else wrapped


@dataclass(frozen=True)
class LoopTiming:
    """Rates and offsets of the loop's discrete blocks (see the module docstring).

    Attributes
    ----------
    frame_period_s : camera period T (s), ``1 / fps``.
    stage_s : the stagger h between consecutive blocks (s), one plant step.
    capture_offset_s : time of the first capture t_c (s), 0 <= t_c < T.
    """

    frame_period_s: float
    stage_s: float
    capture_offset_s: float = 0.0

    def __post_init__(self) -> None:
        require_positive("frame period", self.frame_period_s)
        require_positive("stage (plant step)", self.stage_s)
        require_nonnegative("camera capture offset", self.capture_offset_s)
        if self.capture_offset_s >= self.frame_period_s:
            raise ValueError(
                f"the camera's capture_offset ({self.capture_offset_s:g} s) must be less than "
                f"its frame period ({self.frame_period_s:g} s)"
            )
        steps = self.frame_period_s / self.stage_s
        if steps <= len(STAGES):
            raise ValueError(
                f"the camera's frame period ({self.frame_period_s:g} s) must hold more than "
                f"{len(STAGES)} plant steps ({self.stage_s:g} s) for the staged blocks"
            )

    @classmethod
    def from_rates(
        cls, camera_fps: float, plant_step_s: float, capture_offset_s: float = 0.0
    ) -> LoopTiming:
        """The timing of a camera at ``camera_fps`` (Hz) and a plant step (s)."""
        require_positive("camera fps", camera_fps)
        return cls(1.0 / camera_fps, plant_step_s, capture_offset_s)

    @property
    def rate_hz(self) -> float:
        """The frame rate 1/T (Hz): the rate of every once-per-frame block."""
        return 1.0 / self.frame_period_s

    def offset_s(self, block: str) -> float:
        """Offset (s) of the periodic update of ``block`` (one of :data:`STAGES` but the
        compensator, whose period is its own: :meth:`compensator_offset_s`)."""
        if block not in STAGES[:-1]:
            raise ValueError(f"no once-per-frame stage named {block!r}; stages: {STAGES[:-1]}")
        t = self.capture_offset_s + STAGES.index(block) * self.stage_s
        return _wrap(t, self.frame_period_s)

    def compensator_offset_s(self, rate_hz: float) -> float:
        """Offset (s) of the compensator at its own ``rate_hz``: its first sample after
        each new v_c falls on stage 5 (see the module docstring)."""
        require_positive("adaptive.rate_hz", rate_hz)
        t = self.capture_offset_s + STAGES.index("adaptive_compensator") * self.stage_s
        return _wrap(t, 1.0 / rate_hz)

    def target_hold_offset_s(self, rendered: bool = True) -> float:
        """Offset (s) of the hold that poses the target's geometry.

        For a rendered camera, one stage before each capture, so the image rendered
        at the capture sees the target there. A geometric camera reads the target's
        markers from its motion directly, and the posed geometry only serves the
        range sensor (stage 2) and the visualizer: its hold then samples at the
        capture itself, which takes one event time (one integrator step) per frame
        out of the simulation.
        """
        lead = self.stage_s if rendered else 0.0
        return _wrap(self.capture_offset_s - lead, self.frame_period_s)
