"""LoopTiming: the stagger of the loop's blocks after each frame, derived once."""

import pytest

from mmvs_drake.control.timing import STAGES, LoopTiming


def test_the_shipped_timing_staggers_each_block_by_one_plant_step():
    timing = LoopTiming.from_rates(25.0, 0.002)
    assert timing.frame_period_s == pytest.approx(0.04) and timing.rate_hz == pytest.approx(25)
    offsets = [timing.offset_s(name) for name in STAGES[:-1]]
    assert offsets == pytest.approx([0.0, 0.002, 0.004, 0.006, 0.008])
    # The compensator's first sample after each v_c is stage 5: 10 ms, i.e. 0 mod 10 ms.
    assert timing.compensator_offset_s(100.0) == pytest.approx(0.0)
    assert timing.compensator_offset_s(30.0) == pytest.approx(0.010)
    # The target's geometry is posed one stage before each capture (rendered camera), at
    # the capture itself for a geometric camera.
    assert timing.target_hold_offset_s() == pytest.approx(0.038)
    assert timing.target_hold_offset_s(rendered=False) == pytest.approx(0.0)


def test_a_capture_offset_shifts_every_block():
    timing = LoopTiming.from_rates(25.0, 0.002, capture_offset_s=0.039)
    assert timing.offset_s("camera") == pytest.approx(0.039)
    assert timing.offset_s("alpha_beta_estimator") == pytest.approx(0.001)  # 41 ms mod 40
    assert timing.offset_s("kinematic_controller") == pytest.approx(0.007)
    assert timing.target_hold_offset_s() == pytest.approx(0.037)
    assert timing.compensator_offset_s(100.0) == pytest.approx(0.009)  # 49 ms mod 10


def test_a_rate_off_the_plant_grid_is_allowed():
    timing = LoopTiming.from_rates(30.0, 0.002)
    assert timing.offset_s("kinematic_controller") == pytest.approx(0.008)


@pytest.mark.parametrize(
    "args,message",
    [
        ((200.0, 0.002), "must hold more than 6 plant steps"),
        ((25.0, 0.002, 0.04), "capture_offset"),
        ((25.0, 0.0), "stage"),
        ((0.0, 0.002), "camera fps"),
    ],
)
def test_impossible_timings_are_refused(args, message):
    with pytest.raises(ValueError, match=message):
        LoopTiming.from_rates(*args)


def test_unknown_stage_is_named():
    with pytest.raises(ValueError, match="no once-per-frame stage named 'camera_2'"):
        LoopTiming.from_rates(25.0, 0.002).offset_s("camera_2")
