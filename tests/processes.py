"""Processes for the campaign tests: a Dask scheduler and workers of their own, and the
sockets a process tree listens on. Every server here binds to 127.0.0.1."""

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def start(argv: list[str], log: Path, **kwargs) -> subprocess.Popen:
    """A process in a session of its own (stopped with its children by its group)."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}  # the workers import this checkout
    kwargs.setdefault("stdout", log.open("w"))
    kwargs.setdefault("stderr", subprocess.STDOUT)
    return subprocess.Popen(argv, env=env, cwd=REPO, start_new_session=True, **kwargs)


def stop(process: subprocess.Popen) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGTERM)
    try:
        process.wait(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait(timeout=30)


def listening(pid: int) -> dict[tuple[str, int], int]:
    """``{(ip, port): pid}`` of every listening inet socket of ``pid`` and its children."""
    found = {}
    with contextlib.suppress(psutil.NoSuchProcess):
        root = psutil.Process(pid)
        for proc in [root, *root.children(recursive=True)]:
            with contextlib.suppress(psutil.NoSuchProcess, psutil.AccessDenied):
                for conn in proc.net_connections(kind="inet"):
                    if conn.status == psutil.CONN_LISTEN:
                        found[(conn.laddr.ip, conn.laddr.port)] = proc.pid
    return found


def sigint_blocked_and_ignored(pid: int) -> tuple[bool, bool]:
    """Whether SIGINT is blocked in the main thread of ``pid``, and ignored (Linux)."""
    status = dict(
        line.split(":\t", 1) for line in Path(f"/proc/{pid}/status").read_text().splitlines()
    )
    bit = 1 << (signal.SIGINT - 1)
    return bool(int(status["SigBlk"], 16) & bit), bool(int(status["SigIgn"], 16) & bit)


@contextlib.contextmanager
def dask_cluster(tmp_path: Path, workers: int, options: tuple[str, ...] = (), security=None):
    """A ``dask scheduler`` and ``workers`` one-thread ``dask worker`` processes on
    127.0.0.1 (with ``options``, e.g. TLS files), stopped on exit; yields
    ``(address, processes)``. Should a test die before its cleanup, the scheduler ends
    once idle for 5 min and the workers 1 min after it."""
    from dask.distributed import Client

    dask = str(BIN / "dask")
    file = tmp_path / "scheduler.json"
    scheduler = f"scheduler --scheduler-file {file} --host 127.0.0.1 --port 0 --no-dashboard"
    scheduler += " --dashboard-address 127.0.0.1:0 --idle-timeout 300s"
    processes = [start([dask, *scheduler.split(), *options], tmp_path / "scheduler.log")]
    try:
        deadline = time.monotonic() + 60
        while not file.is_file() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(file.read_text())["address"]
        worker = f"worker {address} --host 127.0.0.1 --nthreads 1 --nworkers 1 --no-dashboard"
        # The worker's HTTP endpoint is there without its dashboard, on every interface
        # unless told.
        worker += " --dashboard-address 127.0.0.1:0 --death-timeout 60s"
        for k in range(workers):
            log = tmp_path / f"worker{k}.log"
            processes.append(start([dask, *worker.split(), *options], log))
        with Client(address, security=security) as client:
            client.wait_for_workers(workers, timeout=90)
        yield address, processes
    finally:
        for process in reversed(processes):
            stop(process)
