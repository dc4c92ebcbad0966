"""Where a campaign's Dask cluster listens, how the client reaches it, and Ctrl-C.

Nothing listens beyond this machine unless the user asks. :func:`campaign_client`'s
``LocalCluster`` binds its scheduler, nannies and workers to 127.0.0.1, and its
scheduler's HTTP endpoint too (a free port; Dask's health and metrics routes), which
serves the dashboard only when asked (``dashboard=True``, ``mmvs sweep --dashboard``).

A remote scheduler is reached over TLS when its address is ``tls://``: the
:class:`distributed.security.Security` of :func:`scheduler_security` holds a CA file, a
certificate and its key (``mmvs sweep --tls-ca-file/--tls-cert/--tls-key``, else Dask's
config keys ``distributed.comm.tls.ca-file``, ``distributed.comm.tls.client.cert`` and
``.key``) and requires encryption, so the client and the cluster each accept only a peer
with a certificate signed by that CA. A ``tcp://`` address off this machine is allowed
(clusters inside a trusted network use it) with one :class:`UnencryptedSchedulerWarning`
(:func:`exposure_warning`): whoever reaches such a scheduler can read the runs and run
code on its workers.

Ctrl-C in a terminal sends SIGINT to every process of its foreground group, the
workers included. The client alone handles it (it writes the rows it has and closes the
cluster); the workers ignore it, as CPython's resource tracker does (bpo-33613): they
start with SIGINT blocked (:func:`_sigint_blocked`; the mask survives fork and exec),
ignore it once started (:func:`dask_setup`, a Dask preload, also for a worker the nanny
restarts), and log nothing as they close (:func:`dask_teardown`).
"""

from __future__ import annotations

import contextlib
import ipaddress
import logging
import os
import signal
import threading
import warnings
from collections.abc import Iterator
from pathlib import Path

#: The address the local cluster's servers bind to.
LOOPBACK_HOST = "127.0.0.1"
#: Dask's schemes whose connections are TLS.
TLS_SCHEMES = ("tls", "wss")
#: Dask's config key of each TLS file (the client's own certificate and key).
TLS_CONFIG_KEYS = {
    "ca_file": "distributed.comm.tls.ca-file",
    "cert": "distributed.comm.tls.client.cert",
    "key": "distributed.comm.tls.client.key",
}
_FLAGS = {"ca_file": "--tls-ca-file", "cert": "--tls-cert", "key": "--tls-key"}


class UnencryptedSchedulerWarning(UserWarning):
    """A ``tcp://`` scheduler off this machine: tasks and results cross the network in
    clear, and anyone who reaches the scheduler can submit code to its workers."""


def split_scheduler_address(address: str) -> tuple[str, str]:
    """``(scheme, host)`` of a Dask address (``tls://10.0.0.5:8786`` → ``("tls",
    "10.0.0.5")``); an address without a scheme is Dask's default (``tcp``)."""
    from distributed.comm.addressing import parse_address, parse_host_port

    scheme, location = parse_address(address)
    try:
        host = parse_host_port(location)[0]
    except ValueError:
        host = location.rsplit(":", 1)[0]
    return scheme, host


def is_loopback_host(host: str) -> bool:
    """True for ``localhost`` and a loopback IP literal (127.0.0.0/8, ::1); a host name
    is not resolved, so any other name counts as off this machine."""
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def exposure_warning(address: str) -> str | None:
    """The warning for a scheduler ``address`` reached without encryption off this
    machine (None: a ``tls://`` address, or a loopback one)."""
    scheme, host = split_scheduler_address(address)
    if scheme in TLS_SCHEMES or is_loopback_host(host):
        return None
    return (
        f"--scheduler {address} is not on this machine and {scheme}:// is neither encrypted "
        "nor authenticated: whoever can reach the scheduler can read the runs and run code "
        "on its workers; outside a network you trust use tls://HOST:PORT with --tls-ca-file, "
        "--tls-cert and --tls-key (docs/campaigns.md)"
    )


def scheduler_security(
    scheduler: str | None,
    ca_file: str | None = None,
    cert: str | None = None,
    key: str | None = None,
):
    """The ``distributed.security.Security`` with which to reach ``scheduler``.

    Parameters
    ----------
    scheduler : the scheduler's address (None: a local cluster, which needs none).
    ca_file, cert, key : PEM files: the CA that signed the cluster's certificates, this
        client's certificate and its private key (None: Dask's config key, then for the
        key: in the certificate's file).

    Returns
    -------
    For a ``tls://`` (or ``wss://``) address, a ``Security`` that requires encryption;
    otherwise None (Dask's config applies, as for any client).

    Raises
    ------
    ValueError
        A TLS file given without a TLS scheduler, a TLS scheduler without a CA file or a
        certificate, or a file that does not exist (each naming its flag).
    """
    given = {"ca_file": ca_file, "cert": cert, "key": key}
    flags = ", ".join(_FLAGS[k] for k, v in given.items() if v is not None)
    if scheduler is None:
        if flags:
            raise ValueError(
                f"{flags}: for --scheduler tls://HOST:PORT only (the local cluster listens "
                f"on {LOOPBACK_HOST})"
            )
        return None
    scheme = split_scheduler_address(scheduler)[0]
    if scheme not in TLS_SCHEMES:
        if flags:
            raise ValueError(f"{flags}: need a tls:// scheduler, got --scheduler {scheduler}")
        return None
    import dask
    from distributed.security import Security

    files = {k: dask.config.get(TLS_CONFIG_KEYS[k]) if v is None else v for k, v in given.items()}
    for name in ("ca_file", "cert"):
        if not files[name]:
            raise ValueError(
                f"--scheduler {scheduler}: TLS needs {_FLAGS[name]} (or Dask's config key "
                f"{TLS_CONFIG_KEYS[name]})"
            )
    for name, path in files.items():
        if path and not Path(path).is_file():
            raise ValueError(f"{_FLAGS[name]} {path}: no such file")
    return Security(
        tls_ca_file=files["ca_file"],
        tls_client_cert=files["cert"],
        tls_client_key=files["key"] or None,
        require_encryption=True,
    )


def dask_setup(worker) -> None:
    """Dask's preload hook, run in each worker process of :func:`campaign_client`'s
    ``LocalCluster`` as it starts: the worker ignores SIGINT (the module docstring)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def dask_teardown(worker) -> None:
    """Dask's preload hook as a worker of that ``LocalCluster`` starts to close: it logs
    nothing more (its close may cut a heartbeat still in flight, which Dask logs as an
    ERROR with a traceback that says nothing about the campaign)."""
    logging.disable(logging.CRITICAL)


@contextlib.contextmanager
def _sigint_blocked() -> Iterator[None]:
    """SIGINT blocked in this thread while inside, so in the threads it starts and in the
    processes they start (the mask is inherited); a SIGINT that comes meanwhile is
    delivered on exit. Does nothing off the main thread or without ``pthread_sigmask``.

    The resource tracker is started first: it unblocks SIGINT in the thread that starts
    it, which would otherwise be the cluster's event loop, before the workers."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(
        signal, "pthread_sigmask"
    ):
        yield
        return
    from multiprocessing import resource_tracker

    resource_tracker.ensure_running()
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _remote_client(scheduler: str, security, dashboard: bool):
    """A ``Client`` of ``scheduler`` (:func:`campaign_client`'s arguments); a failed
    connection is one ``OSError`` naming the address and Dask's last error (a refused TLS
    handshake, a port that is closed)."""
    from dask.distributed import Client

    if dashboard:
        raise ValueError(
            "--dashboard: for the local cluster only (a scheduler serves its own: "
            "dask scheduler --dashboard-address 127.0.0.1:8787)"
        )
    text = exposure_warning(scheduler)
    if text is not None:
        warnings.warn(text, UnencryptedSchedulerWarning, stacklevel=4)
    if security is None:
        security = scheduler_security(scheduler)
    try:
        return Client(scheduler, security=security)
    except OSError as err:
        text, cause = str(err), str(err.__cause__ or "")
        if cause and cause not in text:
            text += f" ({cause})"
        raise OSError(f"--scheduler {scheduler}: {text}") from err


@contextlib.contextmanager
def _local_cluster(workers: int | None, dashboard: bool) -> Iterator:
    """The ``LocalCluster`` of :func:`campaign_client`, closed on exit."""
    from dask.distributed import LocalCluster

    if dashboard:
        import importlib.util

        if importlib.util.find_spec("bokeh") is None:
            raise ValueError(
                "--dashboard: Dask's dashboard needs bokeh (pip install 'mmvs_drake[dashboard]')"
            )
    with contextlib.ExitStack() as stack:
        with _sigint_blocked():  # entered inside: a SIGINT delivered on unblocking closes it
            cluster = stack.enter_context(
                LocalCluster(
                    n_workers=workers or os.cpu_count() or 1,
                    threads_per_worker=1,
                    processes=True,
                    host=LOOPBACK_HOST,
                    scheduler_port=0,
                    dashboard_address=f"{LOOPBACK_HOST}:0",
                    # The HTTP endpoint is there either way; the dashboard only if asked.
                    scheduler_kwargs={"dashboard": dashboard},
                    silence_logs=40,
                    preload=[__name__],  # dask_setup, dask_teardown
                )
            )
        yield cluster


@contextlib.contextmanager
def campaign_client(
    scheduler: str | None = None,
    workers: int | None = None,
    security=None,
    dashboard: bool = False,
) -> Iterator:
    """A ``dask.distributed.Client``.

    Parameters
    ----------
    scheduler : an existing scheduler's address (``tls://10.0.0.5:8786``; a ``tcp://``
        one off this machine gives an :class:`UnencryptedSchedulerWarning`).
    workers : else the worker processes of a new ``LocalCluster`` on 127.0.0.1 (default
        one per core), one thread each, with SIGINT blocked (the module docstring).
    security : a ``distributed.security.Security`` for ``scheduler`` (None: from Dask's
        config, :func:`scheduler_security`).
    dashboard : the local cluster serves Dask's dashboard on 127.0.0.1 (a free port) and
        its URL is printed; it needs bokeh (``pip install 'mmvs_drake[dashboard]'``).

    Raises
    ------
    ValueError
        ``dashboard`` with a ``scheduler``, or without bokeh.
    OSError
        The scheduler could not be reached.
    """
    from dask.distributed import Client

    if scheduler:
        with _remote_client(scheduler, security, dashboard) as client:
            yield client
        return
    with _local_cluster(workers, dashboard) as cluster, Client(cluster) as client:
        if dashboard:
            print(f"  dashboard: {client.dashboard_link}", flush=True)
        yield client
