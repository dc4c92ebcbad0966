"""What a campaign exposes on the network, and Ctrl-C (mmvs_drake.campaigns.cluster).

A local campaign listens on loopback only (its processes' sockets, listed with psutil
while it runs, with the dashboard asked for); Ctrl-C (SIGINT to the process group, as a
terminal sends it) prints one line, exits 130 and leaves a table that a rerun resumes.
A remote campaign runs over TLS against a scheduler and a worker started with a CA and
certificates made here (trustme), which refuse a client without them. Every socket is
on 127.0.0.1; short runs of Experiment II on the reduced plant, started on target.
"""

import json
import os
import signal
import socket
import ssl
import subprocess
import time
import urllib.error
import urllib.request

import dask
import pytest
import trustme
from processes import (
    BIN,
    REPO,
    dask_cluster,
    listening,
    sigint_blocked_and_ignored,
    start,
    stop,
)

from mmvs_drake.campaigns import table
from mmvs_drake.campaigns.cluster import (
    TLS_CONFIG_KEYS,
    UnencryptedSchedulerWarning,
    campaign_client,
    exposure_warning,
    scheduler_security,
)
from mmvs_drake.experiments.cli import main

LOOPBACK = {"127.0.0.1", "::1"}
INTERRUPTED = "mmvs: interrupted (Ctrl-C)\n"


def _sweep_argv(out, runs: int, *extra: str) -> list[str]:
    argv = ["sweep", "experiment2", "--runs", str(runs), "--out", str(out), "--seed", "3"]
    argv += ["--plant", "reduced", "--duration", "2", "--set", "xi0_px=[0.0, -50.0, 50.0]"]
    return [*argv, "--vary", "target.speed_mps=uniform(0.05,0.3)", *extra]


# What a scheduler address exposes, and the Security it is reached with.


def test_only_a_tcp_scheduler_off_this_machine_gives_a_warning():
    for address in (
        "tcp://127.0.0.1:8786",
        "tcp://127.3.2.1:8786",
        "tcp://localhost:8786",
        "tcp://[::1]:8786",
        "tls://10.0.0.5:8786",
        "tls://cluster.example.org:8786",
    ):
        assert exposure_warning(address) is None, address
    for address in ("tcp://10.0.0.5:8786", "10.0.0.5:8786", "tcp://cluster.example.org:8786"):
        text = exposure_warning(address)
        assert text.startswith(f"--scheduler {address} is not on this machine"), address
        for word in ("neither encrypted nor authenticated", "run code", "tls://"):
            assert word in text
        for flag in ("--tls-ca-file", "--tls-cert", "--tls-key"):
            assert flag in text


@pytest.fixture(scope="module")
def certificates(tmp_path_factory):
    """PEM files of a CA and a certificate it signed for 127.0.0.1 (server and client
    alike), and of another CA's certificate: ``{name: path}``."""
    folder = tmp_path_factory.mktemp("tls")
    files = {}
    for prefix, ca in (("", trustme.CA()), ("other-", trustme.CA())):
        issued = ca.issue_cert("127.0.0.1")
        for name, pem in (
            ("ca", ca.cert_pem),
            ("cert", issued.cert_chain_pems[0]),
            ("key", issued.private_key_pem),
        ):
            files[prefix + name] = folder / f"{prefix}{name}.pem"
            pem.write_to_path(files[prefix + name])
    return files


def test_a_tls_scheduler_gets_a_security_from_the_flags_or_dasks_config(certificates):
    ca, cert, key = (str(certificates[k]) for k in ("ca", "cert", "key"))
    security = scheduler_security("tls://10.0.0.5:8786", ca, cert, key)
    assert (security.tls_ca_file, security.tls_client_cert, security.tls_client_key) == (
        ca,
        cert,
        key,
    )
    assert security.require_encryption
    other = str(certificates["other-ca"])
    config = {TLS_CONFIG_KEYS["ca_file"]: other, TLS_CONFIG_KEYS["cert"]: cert}
    config[TLS_CONFIG_KEYS["key"]] = key
    with dask.config.set(config):
        security = scheduler_security("tls://10.0.0.5:8786")
        assert (security.tls_ca_file, security.tls_client_key) == (other, key)
        assert scheduler_security("tls://10.0.0.5:8786", ca_file=ca).tls_ca_file == ca
    assert scheduler_security("tcp://10.0.0.5:8786") is None
    assert scheduler_security(None) is None


def test_bad_tls_arguments_are_refused_naming_the_flag(certificates, tmp_path):
    ca, cert = str(certificates["ca"]), str(certificates["cert"])
    cases = (
        ((None, ca, None, None), r"^--tls-ca-file: for --scheduler tls://HOST:PORT only"),
        (("tcp://10.0.0.5:8786", None, cert, cert), r"^--tls-cert, --tls-key: need a tls://"),
        (("tls://10.0.0.5:8786", None, cert, None), r"TLS needs --tls-ca-file \(or Dask's "),
        (("tls://10.0.0.5:8786", ca, None, None), r"TLS needs --tls-cert \(or Dask's config"),
        (("tls://10.0.0.5:8786", ca, str(tmp_path / "x.pem"), None), r"^--tls-cert .*x\.pem: no"),
    )
    for args, message in cases:
        with pytest.raises(ValueError, match=message):
            scheduler_security(*args)


def test_the_cli_prints_one_warning_for_an_unencrypted_remote_scheduler(
    monkeypatch, tmp_path, capsys
):
    def refuse(scheduler, security):  # no connection leaves this machine
        raise OSError("refused here")

    monkeypatch.setattr("dask.distributed.Client", refuse)
    argv = _sweep_argv(tmp_path / "out", 2, "--scheduler", "tcp://10.0.0.5:8786")
    assert main(argv) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 2
    assert lines[0] == f"mmvs: warning: {exposure_warning('tcp://10.0.0.5:8786')}"
    assert lines[1] == "mmvs: error: --scheduler tcp://10.0.0.5:8786: refused here"
    with pytest.warns(UnencryptedSchedulerWarning), pytest.raises(OSError, match="refused"):
        with campaign_client("tcp://10.0.0.5:8786"):
            pass


# A local campaign: its sockets, its dashboard, Ctrl-C.


def _status(url: str) -> int:
    try:
        with urllib.request.urlopen(url, timeout=30) as response:
            return response.status
    except urllib.error.HTTPError as err:
        return err.code


def test_a_local_cluster_binds_to_loopback_and_serves_no_dashboard_unless_asked():
    with campaign_client(workers=1) as client:
        info = client.scheduler_info()
        port = info["services"]["dashboard"]
        assert info["address"].startswith("tcp://127.0.0.1:")
        assert all(w.startswith("tcp://127.0.0.1:") for w in info["workers"])
        assert _status(f"http://127.0.0.1:{port}/health") == 200  # Dask's HTTP endpoint
        assert _status(f"http://127.0.0.1:{port}/status") == 404  # without the dashboard


@pytest.fixture(scope="module")
def interrupted_sweep(tmp_path_factory):
    """A 6-run sweep with its dashboard, sent SIGINT as a terminal sends Ctrl-C (to its
    process group) once its second run is saved; the sockets its processes listened on
    meanwhile and the dashboard's answer. Then the same sweep again, to resume it."""
    folder = tmp_path_factory.mktemp("ctrl_c")
    out = folder / "sweep"
    argv = [str(BIN / "mmvs"), *_sweep_argv(out, 6, "--workers", "1", "--save-signals")]
    log = folder / "stdout.log"
    process = start([*argv, "--dashboard"], log, stderr=subprocess.PIPE, text=True)
    second = out / "signals" / "paper+adaptive" / "00001.npz"
    listeners, status = {}, None
    try:
        deadline = time.monotonic() + 120
        while not second.is_file():
            assert process.poll() is None, "the sweep ended before its second run"
            assert time.monotonic() < deadline, "no second run in 120 s"
            listeners.update(listening(process.pid))
            url = [line for line in log.read_text().splitlines() if "dashboard: " in line]
            if status is None and url:
                status = _status(url[0].split("dashboard: ")[1])
            time.sleep(0.05)
        listeners.update(listening(process.pid))
        workers = set(listeners.values()) - {process.pid}
        masks = {pid: sigint_blocked_and_ignored(pid) for pid in workers}
        os.killpg(process.pid, signal.SIGINT)
        stderr = process.communicate(timeout=60)[1]
    finally:
        if process.poll() is None:
            stop(process)
    first = {
        "returncode": process.returncode,
        "stderr": stderr,
        "stdout": log.read_text(),
        "listeners": listeners,
        "pid": process.pid,
        "dashboard_status": status,
        "worker_sigint": masks,
        "rows": len(table.read_table(out)),
    }
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    rerun = subprocess.run(argv, capture_output=True, text=True, env=env, cwd=REPO, timeout=300)
    return out, first, rerun


@pytest.mark.slow
def test_a_local_campaign_listens_on_loopback_only(interrupted_sweep):
    _, first, _ = interrupted_sweep
    listeners = first["listeners"]
    # The scheduler, its HTTP endpoint and the nanny in the client; the worker and its
    # HTTP endpoint in the worker process.
    assert len(listeners) >= 5 and len(set(listeners.values())) >= 2, listeners
    assert {ip for ip, _ in listeners} <= LOOPBACK, listeners
    url = [line for line in first["stdout"].splitlines() if "dashboard: " in line]
    assert len(url) == 1 and url[0].startswith("  dashboard: http://127.0.0.1:"), url
    port = int(url[0].split(":")[-1].split("/")[0])
    assert listeners.get(("127.0.0.1", port)) == first["pid"]
    assert first["dashboard_status"] == 200


@pytest.mark.slow
def test_ctrl_c_prints_one_line_exits_130_and_the_rerun_resumes(interrupted_sweep):
    out, first, rerun = interrupted_sweep
    assert first["stderr"] == INTERRUPTED
    assert first["returncode"] == 130
    # The worker process started with SIGINT blocked, and its preload ignores it.
    assert list(first["worker_sigint"].values()) == [(True, True)], first["worker_sigint"]
    done = first["rows"]
    assert 1 <= done < 6  # the first run at least finished before Ctrl-C
    assert rerun.returncode == 0, rerun.stderr
    assert f"ran {6 - done} run(s), {done} already done" in rerun.stdout
    frame = table.read_table(out)
    assert list(frame["index"]) == list(range(6)) and frame["completed"].all()
    history = [json.loads(line) for line in (out / "history.jsonl").read_text().splitlines()]
    assert [(h["ran"], h["interrupted"]) for h in history] == [(done, True), (6 - done, False)]


# A remote campaign over TLS.


def _handshake_without_a_certificate(address: str, ca) -> str:
    """The error of a TLS client that trusts ``ca`` but shows no certificate of its own
    (the standard library's, not Dask's, which would not even try)."""
    host, port = address.removeprefix("tls://").rsplit(":", 1)
    context = ssl.create_default_context(cafile=str(ca))
    context.check_hostname = False
    with socket.create_connection((host, int(port)), timeout=30) as raw:
        try:
            with context.wrap_socket(raw) as tls:
                tls.recv(1)  # TLS 1.3: the server's verdict comes after the handshake
        except ssl.SSLError as err:
            return str(err)
    return "accepted"


@pytest.mark.slow
def test_a_sweep_runs_over_tls_and_the_cluster_refuses_clients_without_its_certificates(
    certificates, tmp_path, capsys
):
    files = {k: str(v) for k, v in certificates.items()}
    options = ("--tls-ca-file", files["ca"], "--tls-cert", files["cert"])
    options += ("--tls-key", files["key"])
    security = scheduler_security("tls://127.0.0.1:1", files["ca"], files["cert"], files["key"])
    out = tmp_path / "tls"
    with dask_cluster(tmp_path, 1, ("--protocol", "tls", *options), security) as (address, ps):
        assert address.startswith("tls://127.0.0.1:")
        sockets = {}
        for process in ps:
            sockets.update(listening(process.pid))
        assert sockets and {ip for ip, _ in sockets} <= LOOPBACK, sockets
        assert main(_sweep_argv(out, 4, "--scheduler", address, *options)) == 0
        printed = capsys.readouterr()
        refused = {}
        other = ("--tls-ca-file", files["other-ca"], "--tls-cert", files["other-cert"])
        other += ("--tls-key", files["other-key"])
        with dask.config.set({"distributed.comm.timeouts.connect": "3s"}):
            for name, extra in (
                ("no TLS flags", ()),
                ("another CA's certificate", other),
                ("plain TCP", ()),
            ):
                scheduler = address.replace("tls://", "tcp://") if name == "plain TCP" else address
                argv = _sweep_argv(tmp_path / "refused", 4, "--scheduler", scheduler, *extra)
                assert main(argv) == 2, name
                refused[name] = capsys.readouterr().err
        handshake = _handshake_without_a_certificate(address, certificates["ca"])
    assert "passed 4/4" in printed.out and printed.err == ""
    frame = table.read_table(out)
    assert len(frame) == 4 and frame["completed"].all() and frame["passed"].all()
    assert not frame["worker"].str.endswith(f":{os.getpid()}").any()  # run by the worker
    for name, err in refused.items():
        assert len(err.splitlines()) == 1 and err.startswith("mmvs: error: "), (name, err)
    assert "TLS needs --tls-ca-file" in refused["no TLS flags"]
    assert "certificate verify failed" in refused["another CA's certificate"]
    assert refused["plain TCP"].startswith("mmvs: error: --scheduler tcp://127.0.0.1:")
    assert "CERTIFICATE_REQUIRED" in handshake
    assert not (tmp_path / "refused" / "runs.parquet").exists()
