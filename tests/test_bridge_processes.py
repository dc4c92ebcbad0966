"""The station and the controller as two real processes (``python -m mmvs_drake.bridge``),
started, killed and restarted by the tests; every socket on 127.0.0.1.

- a short Experiment II across two processes follows the one-process run, and each
  process's sockets are on loopback (psutil, while they run);
- the station's watchdog stops the robot when its controller is killed, and a new
  controller resumes from the robot at rest within the acceleration limits (bumpless);
- a controller whose station goes silent gives up in one line;
- bad endpoints are one line, exit 2.

Each process is stopped (SIGKILL to its group) when its test ends, passed or not; every
wait has a timeout, so a hung process fails the test instead of hanging it.
"""

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

from mmvs_drake.bridge import codec
from mmvs_drake.bridge.record import read_recording
from mmvs_drake.experiments.run import RunSpec, run_scenario
from mmvs_drake.robot.limits import robot_limits

REPO = Path(__file__).resolve().parents[1]
SCENARIO = ["experiment2", "--plant", "reduced"]
LOOPBACK = ("127.0.0.1", "::1")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Node:
    """A ``python -m mmvs_drake.bridge`` process, its output in ``log``."""

    def __init__(self, log: Path, *args: str):
        self.log = log
        path = os.pathsep.join((str(REPO), str(REPO / "examples")))  # examples: a controller
        env = dict(os.environ, PYTHONPATH=path, PYTHONUNBUFFERED="1")
        env.pop("MMVS_TRACEBACK", None)
        self.process = subprocess.Popen(
            [sys.executable, "-m", "mmvs_drake.bridge", *args],
            stdout=log.open("w"),
            stderr=subprocess.STDOUT,
            env=env,
            cwd=REPO,
            start_new_session=True,
        )

    def text(self) -> str:
        return self.log.read_text()

    def wait_for(self, words: str, timeout_s: float = 120) -> None:
        deadline = time.monotonic() + timeout_s
        while words not in self.text():
            if self.process.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"no {words!r} from {self.process.args}:\n{self.text()}")
            time.sleep(0.05)

    def wait(self, timeout_s: float = 180) -> int:
        try:
            return self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            pytest.fail(f"{self.process.args} hung:\n{self.text()}")

    def kill(self) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.process.pid, signal.SIGKILL)
        self.process.wait(timeout=30)

    def sockets(self) -> list:
        return psutil.Process(self.process.pid).net_connections(kind="inet")


@pytest.fixture
def nodes():
    """Start nodes with ``nodes(log, *args)``; every one is killed when the test ends."""
    started = []

    def start(log: Path, *args: str) -> Node:
        started.append(Node(log, *args))
        return started[-1]

    yield start
    for node in started:
        node.kill()


def test_two_processes_follow_the_one_process_run_on_loopback(tmp_path, nodes):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    run = [*SCENARIO, "--duration", "4"]
    files = ["--out", str(tmp_path / "station"), "--record", str(tmp_path / "s.mcap")]
    station = nodes(tmp_path / "station.log", "station", *run, "--listen", endpoint, *files)
    control = nodes(tmp_path / "control.log", "control", *run, "--connect", endpoint,
                    "--out", str(tmp_path / "control"))  # fmt: skip
    control.wait_for("following the station's clock from t = 0.000 s")
    sockets = {"station": station.sockets(), "control": control.sockets()}
    assert control.wait() == 0, control.text()
    assert station.wait() == 0, station.text()
    port = int(endpoint.rsplit(":", 1)[1])
    for name, found in sockets.items():
        assert found, name
        for s in found:
            assert s.type == socket.SOCK_STREAM, (name, s)  # no UDP: no scouting
            assert s.laddr.ip in LOOPBACK and (not s.raddr or s.raddr.ip in LOOPBACK), (name, s)
            assert s.status != psutil.CONN_LISTEN or (name, s.laddr.port) == ("station", port)
    assert any(s.raddr and s.raddr.port == port for s in sockets["control"])
    link = json.loads((tmp_path / "station" / "link.json").read_text())
    # (No watchdog assertion: on a machine loaded enough to hold a process 0.12 s, the
    # station rightly zeroes a late command.)
    assert link["commands_received"] > 100
    assert (
        link["camera_to_command"]["count"] > 50 and link["command_age_on_arrival"]["median_ms"] > 0
    )
    # The same run in one process: the link only delays the commands by a few ms.
    one = run_scenario(RunSpec("experiment2", plant="reduced", duration_s=4.0).load(), None,
                       figures=False, replay=False).signals  # fmt: skip
    two = np.load(tmp_path / "station" / "signals.npz")
    assert np.max(np.abs(two["q_true"] - one["q_true"])) < 0.02
    assert np.nanmax(np.abs(two["features"] - one["features"])) < 5.0
    assert np.max(np.abs(two["q_true"][-1, :2] - two["q_true"][0, :2])) > 0.02  # it moved
    control_summary = json.loads((tmp_path / "control" / "control.json").read_text())
    assert control_summary["controller"] == "paper+adaptive" and control_summary["end_s"] == 4.0
    assert set(read_recording(tmp_path / "s.mcap").messages) >= {"/odom", "/cmd_vel", "/scan"}


def _commands_since(path: Path, robot, start_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The commands the station received that were computed from ``start_s`` on: their
    stamps (s) and v_ref, each /cmd_vel with the /arm_controller/commands sent with it
    (the n-th of each: both are sent together, and none is lost here)."""
    messages = read_recording(path).messages
    twists = [(codec.decode_twist(data, robot), t) for t, data in messages["/cmd_vel"]]
    twists = [(stamp, base, t) for (stamp, base), t in twists if stamp >= round(start_s * 1e9)]
    first_logged = twists[0][2]
    arms = [codec.decode_arm_command(d, robot) for t, d in messages["/arm_controller/commands"]]
    arms = arms[-len(twists) :]
    assert len(messages["/arm_controller/commands"]) - len(arms) >= 1 and first_logged > 0
    stamps = np.array([stamp for stamp, _, _ in twists]) * 1e-9
    return stamps, np.array(
        [[*base, *arm] for (_, base, _), arm in zip(twists, arms, strict=True)]
    )


def test_a_killed_controller_stops_the_robot_and_another_one_resumes_bumplessly(tmp_path, nodes):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    run = [*SCENARIO, "--duration", "120"]  # ended by Ctrl-C, once the restart is seen
    files = ["--out", str(tmp_path / "station"), "--record", str(tmp_path / "s.mcap")]
    station = nodes(tmp_path / "station.log", "station", *run, "--listen", endpoint, *files)
    first = nodes(tmp_path / "first.log", "control", *run, "--connect", endpoint)
    first.wait_for("following the station's clock")
    time.sleep(1.5)
    first.kill()
    time.sleep(1.0)
    # Another controller (examples/proportional_controller.py), whose first command jumps
    # from rest to its proportional law: the gate must ramp it.
    second = nodes(
        tmp_path / "second.log", "control", *run, "--connect", endpoint, "--silence", "1",
        "--out", str(tmp_path / "second"),
        "--controller", "proportional_controller:ProportionalController",
    )  # fmt: skip
    second.wait_for("following the station's clock")
    started = float(second.text().split("clock from t = ")[1].split()[0])
    time.sleep(3.0)
    station.process.send_signal(signal.SIGINT)
    assert station.wait() == 130, station.text()
    assert "interrupted (Ctrl-C) at t = " in station.text()
    # The controller whose station went silent gives up, in one line.
    assert second.wait(60) == 1
    errors = [line for line in second.text().splitlines() if line.startswith("mmvs: error:")]
    assert len(errors) == 1 and "no message from the station for 1 s" in errors[0]
    assert "Traceback" not in second.text()
    link = json.loads((tmp_path / "station" / "link.json").read_text())
    # The kill's event: the last one before the second controller started (a loaded
    # machine may add earlier ones, for the first controller's late commands).
    event = [e for e in link["watchdog"] if e["last_command_s"] < started][-1]
    # 3 frames; the station latches commands each plant step, and its log sees the zeroed
    # v_ref one step after the latch that zeroed it. The event's time is the last /cmd_vel's;
    # the arm's part, latched from its own topic, may time out first, its last command up
    # to a frame earlier on a loaded machine (measured: 0.112 s after the last /cmd_vel).
    timeout, step, frame = 3 * 0.04, 0.002, 0.04
    waited = event["timed_out_s"] - event["last_command_s"]
    assert timeout - frame < waited <= timeout + 2 * step + 1e-9
    assert event["at_rest_s"] is not None and event["at_rest_s"] - event["last_command_s"] < 1.0
    assert event["at_rest_s"] <= started  # at rest when the second controller started
    robot = RunSpec("experiment2").load().robot_model()
    t, resumed = _commands_since(tmp_path / "s.mcap", robot, started)
    assert np.max(np.abs(resumed[0])) <= 1e-3  # from the robot at rest
    # The resumption: the gate ramps to the controller's command until it catches up
    # (control.json), then the controller's own command follows.
    caught_up = json.loads((tmp_path / "second" / "control.json").read_text())["resumed_at_s"]
    assert caught_up and started + 1.0 <= caught_up[0] < started + 1.5  # a 1 s transfer
    ramp = t <= caught_up[0] + 1e-9
    rates = np.abs(np.diff(resumed[ramp], axis=0)) / np.diff(t[ramp])[:, None]
    acceleration = robot_limits(robot).acceleration
    # (The stamps are whole ns: 1e-6 of a 2 ms step.)
    assert np.all(rates <= acceleration * (1 + 1e-6)), np.max(rates / acceleration)
    assert np.max(rates / acceleration) > 0.999  # it did ramp, at the limit
    assert np.max(np.abs(resumed)) > 0.02  # and it drove the robot again


@pytest.mark.parametrize(
    "args, words",
    [
        (["station", "--listen", "tcp/0.0.0.0:7448"], "not on loopback"),
        (["control", "--connect", "tcp/192.168.1.5:7448", "--remote"], "must be TLS"),
        (["control", "--connect", "tls/127.0.0.1:7448"], "needs --tls-ca-file"),
        (
            ["station", "--listen", "tls/127.0.0.1:7448", "--tls-ca-file", "none.pem"],
            "none.pem: no such file",
        ),
        (["control", "--link-drop", "1.5"], "--link-drop must be in [0, 1)"),
        (["station", "--realtime-factor", "0"], "--realtime-factor must be > 0"),
    ],
)
def test_bad_link_options_are_one_line(args, words, capsys):
    from mmvs_drake.bridge.command import main

    assert main([*args[:1], *SCENARIO, *args[1:]]) == 2
    error = capsys.readouterr().err
    assert error.startswith("mmvs: error: ") and words in error and error.count("\n") == 1, error


def test_a_port_in_use_is_one_line(tmp_path, capsys):
    from mmvs_drake.bridge.command import main
    from mmvs_drake.bridge.transport import Link, LinkSettings

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    taken = Link(LinkSettings(listen=(endpoint,)))
    try:
        assert main(["station", *SCENARIO, "--listen", endpoint, "--wait", "0"]) == 2
    finally:
        taken.close()
    error = capsys.readouterr().err
    assert error == f"mmvs: error: --listen {endpoint}: address in use\n"
