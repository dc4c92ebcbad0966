"""The back-drive probes (mmvs_drake/robot/backdrive.py): their references in closed form,
and on the multibody plant the acceleration limits that pass and those that did not
(pioneer_cyton's former 10 rad/s² of yaw, which back-drove θ1 past its no-load speed in
the fault catalogue's reported-tight-fast-arc, and its arm's former 10 rad/s², with which
θ2 back-drove θ3; docs/robots.md#acceleration-limits)."""

from pathlib import Path

import numpy as np
import pytest

from mmvs_drake.robot import backdrive, check
from mmvs_drake.robot.description import ROBOTS_DIR, available_robots, load_robot
from mmvs_drake.robot.limits import robot_limits
from mmvs_drake.robot.plants import robot_plant_params

PIONEER = load_robot("pioneer_cyton")


def test_the_swing_reverses_twice_at_its_rate_and_returns_to_zero():
    t = np.arange(0.0, 3.0, 1e-3)
    y = backdrive.swing(t, start_s=0.5, amplitude=1.2, rate=4.0)  # period 4·1.2/4 = 1.2 s
    assert np.all(y[t < 0.5] == 0.0) and np.all(y[t > 1.7] == 0.0)
    assert y.max() == pytest.approx(1.2, abs=1e-2) and y.min() == pytest.approx(-1.2, abs=1e-2)
    slope = np.diff(y) / np.diff(t)
    assert np.max(np.abs(slope)) == pytest.approx(4.0, rel=1e-6)
    # +rate, then −rate, then +rate: two reversals, at 0.8 s (+1.2) and 1.4 s (−1.2).
    assert t[np.argmax(y)] == pytest.approx(0.8, abs=2e-3)
    assert t[np.argmin(y)] == pytest.approx(1.4, abs=2e-3)


def test_the_probes_hold_each_channel_at_its_limit_clear_of_the_joint_clamp():
    lim = robot_limits(PIONEER)
    clamp = robot_plant_params(PIONEER, "multibody").servo.joint_limit_gain
    made, skipped = backdrive.probes(PIONEER)
    # 5 channels × 2 signs × (the baseline, the 4 others one at a time, all at once).
    assert len(made) == 60 and skipped == []
    for probe in made:
        held = probe.v_ref[probe.held]
        assert np.all(held == probe.sign * lim.velocity[probe.held])  # from t = 0
        others = [c for c in range(5) if c != probe.held]
        assert set(probe.swung) in ({*()}, *({c} for c in others), set(others))
        for c in probe.swung:
            peak = np.max(probe.v_ref[c])
            expected = 0.5 * lim.velocity[c] if c < 2 else min(0.5, 0.15 * lim.acceleration[c])
            sampled = lim.acceleration[c] * backdrive.SAMPLE_S  # the apex falls between samples
            assert peak == pytest.approx(expected, abs=sampled), (probe.held, c)
        same_hold = [p for p in made if (p.held, p.sign) == (probe.held, probe.sign)]
        assert all(np.array_equal(p.q0, probe.q0) for p in same_hold)  # one pose per hold
        k = probe.held - 2
        if k >= 0:  # the joint's travel stays |v|/k_clamp from both of its limits
            end = probe.q0[3 + k] + np.trapezoid(held, probe.times)
            room = lim.velocity[probe.held] / clamp
            for q in (probe.q0[3 + k], end):
                assert lim.joint_lower_rad[k] + room <= q <= lim.joint_upper_rad[k] - room


def test_a_reused_diagram_gives_each_probe_what_a_fresh_one_does():
    made, _ = backdrive.probes(PIONEER)
    a, b = made[7], made[25]
    reused = backdrive.Prober(PIONEER)
    first = reused.held_speeds(a)
    reused.held_speeds(b)
    assert reused.held_speeds(a) == first == backdrive.Prober(PIONEER).held_speeds(a)


def test_the_held_speed_is_measured_where_the_swings_start():
    """θ1 turns about the vertical and keeps its limit; θ2 raised against gravity at
    +1 rad/s slows, its drive's envelope leaving 1 − 1/1.05 of its stall torque there."""
    results, _ = backdrive.run_probes(PIONEER, lambda p: p.swung == (0,) and p.held in (2, 3))
    base = {(r.probe.held, r.probe.sign): r for r in results if not r.probe.swung}
    assert base[(2, 1.0)].held_ratio == pytest.approx(1.0, abs=0.01)
    assert base[(3, 1.0)].held_ratio < check.HELD_FRACTION


def _pioneer_with_accelerations(tmp_path: Path, limits: list[float]):
    text = (ROBOTS_DIR / "pioneer_cyton.yaml").read_text()
    line = next(s for s in text.splitlines() if s.startswith("acceleration_limits:"))
    path = tmp_path / "pioneer_fast.yaml"
    path.write_text(
        text.replace("name: pioneer_cyton", "name: pioneer_fast").replace(
            line, f"acceleration_limits: {limits}"
        )
    )
    return load_robot(str(path))


def _pair(robot, held: int, swung: int):
    results, _ = backdrive.run_probes(robot, lambda p: p.swung == (swung,) and p.held == held)
    return [r for r in results if r.probe.swung]  # the + and − holds


def test_ten_rad_per_s2_back_drove_theta1_and_theta3_and_the_check_names_the_entries(tmp_path):
    """At the former [5, 10, 10, 10, 10]: θ1 held while the yaw reverses reaches about
    1.06 × its limit (1.060 × in reported-tight-fast-arc) and θ3 while θ2 reverses more,
    past the motors' no-load 1.05 ×; at the shipped [4, 4, 4, 4, 4] both stay within; the
    check names both entries with a value it measured to pass."""
    fast = _pioneer_with_accelerations(tmp_path, [5.0, 10.0, 10.0, 10.0, 10.0])
    yaw = _pair(fast, held=2, swung=1)
    assert max(r.peak_ratio for r in yaw) == pytest.approx(1.064, abs=0.006)
    assert not any(r.passed for r in yaw) and yaw[0].baseline_ratio == pytest.approx(1.0, abs=2e-3)
    arm = _pair(fast, held=4, swung=3)
    assert max(r.peak_ratio for r in arm) > 1.055 and not all(r.passed for r in arm)
    assert robot_limits(PIONEER).acceleration.tolist() == [4.0] * 5
    for held, swung in ((2, 1), (4, 3)):
        assert all(r.passed for r in _pair(PIONEER, held, swung))
    report = check.CheckReport(robot=fast.name)
    check._check_backdrive(fast, report)
    errors = {f.field: f.message for f in report.findings if f.level == "error"}
    assert set(errors) == {"acceleration_limits[1]", "acceleration_limits[3]"}
    message = errors["acceleration_limits[1]"]
    assert (
        message.startswith("θ̇1 (theta1) held at ") and "while ω reverses at 10 rad/s²" in message
    )
    value = float(message.split("; at ")[1].split(" rad/s²")[0])
    assert 4.0 <= value < 10.0 and message.endswith("this probe passes (measured)")
    accel = np.array([5.0, value, 10.0, 10.0, 10.0])
    for sign in (1.0, -1.0):  # the value does pass, both ways
        pair = next(p for p in backdrive.hold_probes(fast, 2, sign, accel) if p.swung == (1,))
        assert backdrive.Prober(fast).run([pair])[0].passed


@pytest.mark.long
@pytest.mark.parametrize("name", sorted(available_robots()))
def test_every_shipped_robot_passes_its_one_channel_back_drive_probes(name):
    robot = load_robot(name)
    results, skipped = backdrive.run_probes(robot)
    nv = robot.num_v
    assert len(results) == (2 * nv - len(skipped)) * (nv + 1)  # baseline, nv − 1, all
    paired = [r for r in results if len(r.probe.swung) <= 1]
    worst = max(paired, key=lambda r: r.peak_ratio)
    assert all(r.passed for r in paired), backdrive.describe(robot, worst)
