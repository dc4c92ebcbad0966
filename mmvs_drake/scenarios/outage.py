"""Stale sensors as faults: a sensor that repeats its last output, or gives none (NaN).

A :class:`SensorOutage` block sits between a sensor and the station's ports (the camera's
``features_px``, ``valid``, ``frame_index``; the odometry's ``q``, ``v``; the laser's
``range_distance_m``, ``range_incidence_rad``) when the scenario's
``robot_faults.outage.<sensor>`` is set. Over ``[start_s, end_s)`` it outputs, in mode
``freeze``, the values its input had when the outage began (a camera that repeats its last
frame, frame index included; an odometry or a laser stuck on one reading), or, in mode
``nan``, NaN (no reading at all). Outside the window it passes its input unchanged.
:func:`outage_output` is the rule; the block is its adapter.
"""

# No `from __future__ import annotations`: yaml_load_typed reads field types at run time.
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Optional

import numpy as np
from pydrake.systems.framework import BasicVector, Context, EventStatus, LeafSystem

from mmvs_drake.checks import require_in, require_nonnegative

#: The modes of an outage.
OUTAGE_MODES = ("freeze", "nan")


@dataclass
class Outage:
    """A sensor's outage (a fault).

    Attributes
    ----------
    start_s : when it begins (s, >= 0).
    end_s : when it ends (s, > start_s); null: it lasts to the end of the run.
    mode : ``freeze`` (the last output, repeated) or ``nan`` (no reading: NaN).
    """

    start_s: float = 0.0
    end_s: Optional[float] = None
    mode: str = "freeze"

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, prefix: str = "robot_faults.outage.camera") -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        require_nonnegative(f"{prefix}.start_s", self.start_s)
        if self.end_s is not None and not (
            math.isfinite(self.end_s) and self.end_s > self.start_s
        ):
            raise ValueError(
                f"{prefix}.end_s must be > start_s ({self.start_s!r}), got {self.end_s!r}"
            )
        require_in(f"{prefix}.mode", self.mode, OUTAGE_MODES)

    def active(self, t: float) -> bool:
        """Whether the outage is on at time t."""
        return t >= self.start_s and (self.end_s is None or t < self.end_s)


def outage_output(
    outage: Outage, t: float, value: np.ndarray, latched: np.ndarray | None
) -> np.ndarray:
    """What the port shows at time t: ``value`` outside the outage, else ``latched`` (the
    value when it began; ``value`` itself before it is latched) or NaN."""
    if not outage.active(t):
        return value
    if outage.mode == "nan":
        return np.full_like(value, np.nan)
    return value if latched is None else latched


class SensorOutage(LeafSystem):
    """An outage of one sensor's ports (module docstring).

    Input and output ports of the names and sizes of ``ports``; the state holds each
    port's value at ``outage.start_s`` (latched by one event then) and whether it was.
    """

    def __init__(self, ports: Mapping[str, int], outage: Outage):
        super().__init__()
        outage.validate()
        self._outage = outage
        self._inputs = {}
        self._slices = {}
        start = 0
        for name, size in ports.items():
            self._inputs[name] = self.DeclareVectorInputPort(name, size)
            self._slices[name] = slice(start, start + size)
            start += size
        self._latched = self.DeclareDiscreteState(np.full(start + 1, np.nan))
        for name, size in ports.items():
            self.DeclareVectorOutputPort(name, size, self._calc(name))
        # One event, at the outage's start (a period no run reaches).
        self.DeclarePeriodicDiscreteUpdateEvent(1e9, outage.start_s, self._latch)

    def _latch(self, context: Context, discrete_state) -> EventStatus:
        x = np.empty(self._latched_size(context))
        for name, port in self._inputs.items():
            x[self._slices[name]] = port.Eval(context)
        x[-1] = 1.0
        discrete_state.set_value(self._latched, x)
        return EventStatus.Succeeded()

    def _latched_size(self, context: Context) -> int:
        return context.get_discrete_state(self._latched).size()

    def _calc(self, name: str):
        def calc(context: Context, output: BasicVector) -> None:
            x = context.get_discrete_state(self._latched).get_value()
            latched = x[self._slices[name]] if x[-1] == 1.0 else None
            value = np.asarray(self._inputs[name].Eval(context), dtype=float)
            output.SetFromVector(outage_output(self._outage, context.get_time(), value, latched))

        return calc
