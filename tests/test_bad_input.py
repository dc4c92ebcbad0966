"""Bad input, tried as a user would: the installed `mmvs` command in a subprocess.

Each mistake gives an exit status and ONE line on stderr, ``mmvs: error: …``,
that names what is wrong; no traceback. Ctrl-C stops a run with one line and
status 130; a run writes its folder whole or not at all.

The subprocess imports this checkout's package (PYTHONPATH), whichever one the
environment's ``mmvs`` script was installed from.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
MMVS = Path(sys.executable).parent / "mmvs"


def _command() -> list[str]:
    if MMVS.is_file():
        return [str(MMVS)]
    return [sys.executable, "-m", "mmvs_drake.experiments.cli"]


def _env() -> dict:
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED="1")
    env.pop("MMVS_TRACEBACK", None)
    return env


def mmvs(
    *args: str, cwd: Path | None = None, timeout_s: float = 120
) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*_command(), *args],
        capture_output=True,
        text=True,
        env=_env(),
        cwd=cwd,
        timeout=timeout_s,
    )


def _one_error_line(result: subprocess.CompletedProcess, code: int = 2) -> str:
    lines = result.stderr.splitlines()
    assert result.returncode == code, result.stderr
    assert len(lines) == 1 and lines[0].startswith("mmvs: error: "), result.stderr
    assert "Traceback" not in result.stderr
    return lines[0]


def test_a_yaml_syntax_error_is_file_line_column(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("name: broken\nduration_s: 5\n  seed: 3\n")
    line = _one_error_line(mmvs("run", str(path), "--out", str(tmp_path / "out")))
    assert (
        line == f"mmvs: error: {path}:3:7: YAML syntax error: mapping values are not allowed here"
    )


def test_a_wrong_type_names_the_field(tmp_path):
    result = mmvs("run", "experiment1", "--set", "camera.config.fps=fast")
    line = _one_error_line(result)
    assert line == (
        "mmvs: error: --set camera.config.fps=fast: camera.config.fps: expected a float, "
        "got 'fast'"
    )


def test_an_empty_scenario_file_is_an_error(tmp_path):
    path = tmp_path / "empty.yaml"
    path.write_text("")
    line = _one_error_line(mmvs("run", str(path)))
    assert line.startswith(f"mmvs: error: {path}: the scenario is empty")


def test_out_must_be_a_folder(tmp_path):
    path = tmp_path / "a_file"
    path.write_text("mine\n")
    line = _one_error_line(mmvs("run", "experiment1", "--out", str(path)))
    assert line == f"mmvs: error: --out {path}: is a file, not a folder"
    assert path.read_text() == "mine\n"
    line = _one_error_line(mmvs("run", "experiment1", "--out", str(path / "sub")))
    assert line.startswith(f"mmvs: error: --out {path / 'sub'}: cannot create the folder")


def test_out_is_not_a_folder_of_other_files(tmp_path):
    (tmp_path / "notes.txt").write_text("mine\n")
    line = _one_error_line(mmvs("run", "experiment1", "--out", str(tmp_path)))
    assert line.startswith(f"mmvs: error: --out {tmp_path}: the folder holds files that are not")
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]


@pytest.mark.slow
def test_a_target_out_of_view_is_a_warning_and_the_run_replaces_its_folder(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "fig99_of_an_older_run.png").write_bytes(b"old")
    argv = ["run", "experiment1", "--plant", "reduced", "--duration", "0.2", "--out", str(out)]
    result = mmvs(*argv, "--set", "xi0_px=[400, -70, 68]")
    assert result.returncode == 0, result.stderr
    lines = result.stderr.splitlines()
    assert len(lines) == 2 and "Traceback" not in result.stderr
    for k, line in enumerate(lines):
        assert line.startswith(f"mmvs: warning: marker {k + 1} of the target is not in view")
        assert "the image spans ±320 × ±240 px)" in line
    names = sorted(p.name for p in out.iterdir())
    assert "fig99_of_an_older_run.png" not in names  # the old folder was replaced whole
    assert {"metrics.json", "signals.npz", "scenario.yaml", "replay.html"} <= set(names)
    assert json.loads((out / "metrics.json").read_text())["sim_time_s"] == pytest.approx(0.2)
    assert [p.name for p in tmp_path.iterdir()] == ["run"]  # no staging folder left


@pytest.mark.slow
def test_ctrl_c_is_one_line_and_status_130(tmp_path):
    out = tmp_path / "e2"
    process = subprocess.Popen(
        [*_command(), "run", "experiment2", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
    )
    try:
        header = process.stdout.readline()  # printed once the scenario is loaded
        assert header.startswith("mmvs run experiment2"), header
        time.sleep(3.0)  # into the 60 s simulation
        assert process.poll() is None
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 130
    assert err.splitlines() == ["mmvs: interrupted (Ctrl-C)"]
    # Nothing left: no output folder (created only when a run writes), no staging folder.
    assert list(tmp_path.iterdir()) == []
