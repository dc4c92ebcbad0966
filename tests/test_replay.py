"""The Meshcat replay of a run (mmvs_drake.experiments.replay): a file, and no server URL."""

import logging

import numpy as np
import psutil

from mmvs_drake.experiments.replay import recorder_meshcat, write_replay_html
from mmvs_drake.scenarios.scenario import load_scenario

NOTICE = "Meshcat listening"


def _signals(num_samples: int = 4) -> dict[str, np.ndarray]:
    q = np.tile([0.0, 0.0, 0.0, 0.0, 0.35, -0.15], (num_samples, 1))
    q[:, 0] = np.linspace(0.0, 0.3, num_samples)
    target = np.tile([2.0, 0.0, 0.0, 0.0], (num_samples, 1))
    return {"t": np.linspace(0.0, 0.3, num_samples), "q": q, "target_positions": target}


def test_write_replay_html_prints_no_meshcat_url(tmp_path, capfd, caplog):
    caplog.set_level(logging.INFO)
    drake_level = logging.getLogger("drake").level
    path = write_replay_html(_signals(), load_scenario("experiment2"), tmp_path / "replay.html")
    assert path.read_text().lstrip().lower().startswith("<!doctype html")
    out, err = capfd.readouterr()
    assert NOTICE not in out and NOTICE not in err and NOTICE not in caplog.text
    # Drake's logger is as it was, and the check above would see the notice.
    assert logging.getLogger("drake").level == drake_level
    recorder_meshcat()
    out, err = capfd.readouterr()
    assert NOTICE in out + err + caplog.text


def test_the_recording_meshcat_listens_on_loopback_only():
    meshcat = recorder_meshcat()
    ips = {
        c.laddr.ip
        for c in psutil.Process().net_connections(kind="inet")
        if c.status == psutil.CONN_LISTEN and c.laddr.port == meshcat.port()
    }
    assert ips and ips <= {"127.0.0.1", "::1"}, ips
