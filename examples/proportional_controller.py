"""A controller of your own: proportional IBVS on the camera's features, v = −λ J⁺ (ξ − ξd).

Written only against mmvs_drake's controller interface (docs/controllers.md). Run it
from any folder on PYTHONPATH, with every tool of the toolkit:

    mmvs run experiment2 --controller proportional_controller:ProportionalController
    mmvs run experiment2 --controller proportional_controller:ProportionalController \
        --set controller.gain=0.3
"""

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from pydrake.systems.framework import LeafSystem

from mmvs_drake.control.interface import Controller, StationInfo
from mmvs_drake.vision.projection import stack_image_jacobians, visual_jacobian


@dataclass
class ProportionalConfig:
    """gain: λ (1/s) on the normalized error (ξ − ξd)/f; the command stops while a marker
    is unseen."""

    gain: float = 0.2

    def __post_init__(self):
        if not self.gain > 0:
            raise ValueError(f"gain must be > 0, got {self.gain!r}")


class ProportionalIbvs(LeafSystem):
    """Inputs ``q``, ``features_px``, ``valid``; outputs ``v_ref`` and ``xi_tilde_px``."""

    def __init__(self, config: ProportionalConfig, station: StationInfo):
        super().__init__()
        self.config, self.station = config, station
        robot, timing = station.robot, station.timing
        self._q = self.DeclareVectorInputPort("q", robot.num_q)
        self._features = self.DeclareVectorInputPort("features_px", 4)
        self._valid = self.DeclareVectorInputPort("valid", 2)
        self._v_ref = self.DeclareDiscreteState(robot.num_v)
        self._error = self.DeclareDiscreteState(np.full(3, np.nan))
        self.DeclareStateOutputPort("v_ref", self._v_ref)
        self.DeclareStateOutputPort("xi_tilde_px", self._error)
        offset = timing.offset_s("kinematic_controller")  # once per frame, after it arrives
        self.DeclarePeriodicDiscreteUpdateEvent(timing.frame_period_s, offset, self._update)

    def _update(self, context, state):
        s, f_px = self.station, self.station.camera.focal_px
        u1, v1, _u2, v2 = features = self._features.Eval(context)
        xi = np.array([u1, v1, v2])
        if not (np.all(self._valid.Eval(context) > 0.5) and v2 - v1 > 1.0):
            state.set_value(self._v_ref, np.zeros(s.robot.num_v))  # unseen: stop
            return
        depth = f_px * s.marker_separation_m / (v2 - v1)  # the mast's image height
        q = self._q.Eval(context)
        R_CW = s.kinematics.X_WC(q).rotation().inverse().matrix()
        J_I = stack_image_jacobians(features, [depth, depth], f_px)
        J = visual_jacobian(J_I, R_CW, s.kinematics.camera_jacobian(q)) / f_px
        v = -self.config.gain * np.linalg.pinv(J) @ ((xi - s.xi_d_px) / f_px)
        v *= min(1.0, float(np.min(s.limits.velocity / np.maximum(np.abs(v), 1e-12))))
        state.set_value(self._v_ref, v)
        state.set_value(self._error, s.xi_d_px - xi)


class ProportionalController(Controller):
    """Proportional IBVS on the whole body, within the robot's velocity limits."""

    Config = ProportionalConfig
    description = "proportional IBVS -λ J⁺(ξ − ξd) (examples/proportional_controller.py)"
    signals: ClassVar = {"xi_tilde_px": "xi_tilde_px"}

    def make_system(self):
        return ProportionalIbvs(self.config, self.station)
