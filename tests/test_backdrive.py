"""The back-drive probe (mmvs_drake/robot/backdrive.py): its references in closed form,
and on the multibody plant the acceleration limits that pass and the one that did not
(pioneer_cyton's former 10 rad/s² of yaw, which back-drove θ1 past its no-load speed in
the fault catalogue's reported-tight-fast-arc; docs/robots.md#acceleration-limits)."""

from pathlib import Path

import numpy as np
import pytest

from mmvs_drake.robot import backdrive, check
from mmvs_drake.robot.description import ROBOTS_DIR, available_robots, load_robot
from mmvs_drake.robot.limits import robot_limits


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
    held = backdrive.hold(t, -0.7, 5.0)
    assert held[0] == 0.0 and held[-1] == -0.7
    assert np.max(np.abs(np.diff(held))) / 1e-3 == pytest.approx(5.0)


def test_a_probe_holds_its_channel_at_the_limit_within_the_joint_range():
    robot = load_robot("pioneer_cyton")
    lim = robot_limits(robot)
    probe = backdrive.make_probe(robot, held=2, sign=-1.0, swung=(1,))  # θ̇1 under ω
    assert probe is not None and probe.held == 2
    assert probe.v_ref[2].min() == -lim.velocity[2] and probe.v_ref[1].max() > 0
    assert np.all(probe.v_ref[[0, 3, 4]] == 0.0)
    travel = -np.trapezoid(probe.v_ref[2], probe.times)
    assert probe.q0[3] - travel >= lim.joint_lower_rad[0]
    # θ3 from home (−1.23 rad) cannot run −1 rad/s for the probe's length: it starts higher.
    low = backdrive.make_probe(robot, held=4, sign=-1.0, swung=(1,))
    assert low.q0[5] > robot.home_q()[5]
    assert low.q0[5] - np.trapezoid(-low.v_ref[4], low.times) >= lim.joint_lower_rad[2]
    # Every joint both ways under each platform channel, and each platform channel both
    # ways under the whole arm: 3·2·2 + 2·2.
    made, skipped = backdrive.probes(robot)
    assert len(made) == 16 and skipped == []


def _pioneer_with_yaw_acceleration(tmp_path: Path, value: float):
    text = (ROBOTS_DIR / "pioneer_cyton.yaml").read_text()
    line = next(s for s in text.splitlines() if s.startswith("acceleration_limits:"))
    limits = [float(x) for x in line.split("[")[1].split("]")[0].split(",")]
    limits[1] = value
    path = tmp_path / "pioneer_yaw.yaml"
    path.write_text(
        text.replace("name: pioneer_cyton", "name: pioneer_yaw").replace(
            line, f"acceleration_limits: {limits}"
        )
    )
    return load_robot(str(path))


def test_the_yaw_limit_of_ten_back_drives_theta1_and_the_check_names_the_field(tmp_path):
    """θ1 held at +1 rad/s while the base's yaw reverses: at 10 rad/s² it reaches 1.06 ×
    its limit, past the motors' no-load 1.05 × (as in reported-tight-fast-arc, 1.060 ×);
    at the shipped 4 rad/s², 1.033 ×."""
    fast = _pioneer_with_yaw_acceleration(tmp_path, 10.0)
    result = backdrive.run_probe(fast, backdrive.make_probe(fast, 2, 1.0, (1,)))
    assert result.no_load_ratio == pytest.approx(1.05)
    assert result.peak_ratio == pytest.approx(1.064, abs=0.004) and not result.passed
    shipped = load_robot("pioneer_cyton")
    assert robot_limits(shipped).acceleration[1] == 4.0
    result = backdrive.run_probe(shipped, backdrive.make_probe(shipped, 2, 1.0, (1,)))
    assert result.peak_ratio == pytest.approx(1.033, abs=0.004) and result.passed
    report = check.CheckReport(robot=fast.name)
    check._check_backdrive(fast, report)
    errors = [f for f in report.findings if f.level == "error"]
    assert [f.field for f in errors] == ["acceleration_limits"] * 2
    assert "θ̇1 held at +its limit while ω at 10 rad/s² reverse(s): 1.06" in errors[0].message


@pytest.mark.long
@pytest.mark.parametrize("name", sorted(available_robots()))
def test_every_shipped_robot_passes_its_back_drive_probes(name):
    robot = load_robot(name)
    results = backdrive.run_probes(robot)
    p, n = robot.num_platform_v, robot.num_arm_joints
    assert len(results) + len(backdrive.probes(robot)[1]) == 2 * p * (n + 1)
    worst = max(results, key=lambda r: r.peak_ratio)
    assert all(r.passed for r in results), backdrive.describe(robot, worst)
