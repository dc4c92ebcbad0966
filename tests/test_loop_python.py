"""benchmarks.loop_python: exclusive callback times, the wrapping of declared callbacks."""

import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, LeafSystem

from mmvs_drake.benchmarks.loop_python import (
    LOOP_BLOCKS,
    CallbackTimer,
    loop_python_per_frame_ms,
    timed_callbacks,
)


class _Named:
    def __init__(self, name: str):
        self._name = name

    def get_name(self) -> str:
        return self._name


class _FakeClock:
    """A clock that advances by the amounts the callbacks ask for."""

    def __init__(self):
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_a_nested_callback_is_charged_to_its_own_system_only():
    clock = _FakeClock()
    timer = CallbackTimer(clock)

    def inner_work():
        clock.t += 2.0

    inner = timer.wrap(_Named("plant"), inner_work)

    def outer_work():
        clock.t += 1.0
        inner()
        clock.t += 0.5

    outer = timer.wrap(_Named("controller"), outer_work)
    outer()
    outer()
    assert timer.seconds == pytest.approx({"controller": 3.0, "plant": 4.0})
    assert timer.calls == {"controller": 2, "plant": 2}
    timer.reset()
    assert not timer.seconds and not timer.calls


class _Counter(LeafSystem):
    def __init__(self):
        super().__init__()
        self._x = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(0.1, 0.0, self._update)
        self.DeclareVectorOutputPort("y", 1, self._calc_y, {self.xd_ticket()})

    def _update(self, context, discrete_state):
        discrete_state.set_value(self._x, context.get_discrete_state(self._x).get_value() + 1.0)

    def _calc_y(self, context, output: BasicVector):
        output.SetFromVector(context.get_discrete_state(self._x).get_value())


def test_timed_callbacks_wraps_what_is_declared_inside_and_restores_leaf_system():
    original = LeafSystem.DeclarePeriodicDiscreteUpdateEvent
    timer = CallbackTimer()
    with timed_callbacks(timer):
        system = _Counter()
    assert LeafSystem.DeclarePeriodicDiscreteUpdateEvent is original
    system.set_name("counter")
    simulator = Simulator(system)
    simulator.AdvanceTo(0.95)  # updates at 0, 0.1, …, 0.9
    context = simulator.get_context()
    assert system.get_output_port().Eval(context)[0] == 10.0
    assert timer.calls["counter"] == 11  # ten updates and one output evaluation
    assert timer.seconds["counter"] > 0.0
    unwrapped = _Counter()  # built outside: not timed
    Simulator(unwrapped).AdvanceTo(0.95)
    assert timer.calls["counter"] == 11


def test_loop_python_per_frame_counts_the_loop_blocks():
    result = loop_python_per_frame_ms("experiment2", "reduced", duration_s=2.0)
    assert result["frames"] == 50
    assert set(result["blocks"]) == set(LOOP_BLOCKS)
    assert all(ms > 0.0 for ms in result["blocks"].values())
    assert result["loop_ms_per_frame"] == pytest.approx(sum(result["blocks"].values()))
    calls = result["calls_per_frame"]
    assert calls["kinematic_controller"] == pytest.approx(1.0, abs=0.03)  # + initialization
    assert calls["adaptive_compensator"] == pytest.approx(4.0, abs=0.03)  # 100 Hz, 25 fps
    assert "geometric_camera" in result["other_python_ms_per_frame"]
    assert not set(LOOP_BLOCKS) & set(result["other_python_ms_per_frame"])
    assert result["realtime_factor"] == result["duration_s"] / result["wall_s"]  # no time bound
    with pytest.raises(ValueError, match="clock must be one of"):
        loop_python_per_frame_ms("experiment2", "reduced", duration_s=0.1, clock="sundial")
