"""The link: Zenoh sessions on loopback (unless asked), publishers and subscribers of the
topic map's key expressions, and the link's faults for tests.

A session is a peer that listens (the station) or a client that connects (the control
node), with multicast and gossip scouting off, so it opens no socket but its own
endpoints: :func:`zenoh_config` builds the configuration, :func:`check_endpoints` refuses
an endpoint off this machine unless the user asks for a remote link (``--remote``), which
must be TLS (``tls/HOST:PORT`` with a CA and certificates, mutual TLS).
"""

from __future__ import annotations

import hashlib
import heapq
import ipaddress
import itertools
import json
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import zenoh

from mmvs_drake.bridge import DEFAULT_ENDPOINT
from mmvs_drake.bridge.topics import TOPICS, dds_type_name, key_expr

PROTOCOLS = ("tcp", "tls")


@dataclass(frozen=True)
class LinkSettings:
    """Where a session listens and connects, and its TLS files.

    Attributes
    ----------
    listen, connect : endpoints ``tcp/HOST:PORT`` or ``tls/HOST:PORT``.
    remote : the user's consent to an endpoint off this machine (``--remote``).
    tls_ca_file, tls_cert, tls_key : PEM files of the CA that signs the peers'
        certificates, and of this side's certificate and key (mutual TLS).
    """

    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    remote: bool = False
    tls_ca_file: str | None = None
    tls_cert: str | None = None
    tls_key: str | None = None

    @property
    def mode(self) -> str:
        """``peer`` when it listens, else ``client``."""
        return "peer" if self.listen else "client"

    @property
    def tls(self) -> bool:
        return any(e.startswith("tls/") for e in (*self.listen, *self.connect))


def split_endpoint(flag: str, endpoint: str) -> tuple[str, str, int]:
    """(protocol, host, port) of ``tcp/HOST:PORT`` (``[::1]`` for IPv6).

    Raises
    ------
    ValueError
        Naming ``flag`` and the endpoint.
    """
    protocol, _, address = endpoint.partition("/")
    host, _, port = address.rpartition(":")
    if protocol not in PROTOCOLS or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(
            f"{flag} {endpoint}: give tcp/HOST:PORT (loopback, e.g. {DEFAULT_ENDPOINT}) or "
            "tls/HOST:PORT"
        )
    return protocol, host.strip("[]"), int(port)


def is_loopback_host(host: str) -> bool:
    """True for ``localhost`` and the loopback addresses (127.0.0.0/8, ::1)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_endpoints(settings: LinkSettings) -> None:
    """Refuse what the house rule forbids: an endpoint off loopback without ``--remote``,
    a remote one that is not TLS, TLS without its files.

    Raises
    ------
    ValueError
        One line naming the flag and the endpoint.
    """
    for flag, endpoints in (("--listen", settings.listen), ("--connect", settings.connect)):
        for endpoint in endpoints:
            protocol, host, _ = split_endpoint(flag, endpoint)
            if not is_loopback_host(host) and not settings.remote:
                raise ValueError(
                    f"{flag} {endpoint}: not on loopback; a link off this machine needs "
                    "--remote and a tls/ endpoint with --tls-ca-file, --tls-cert, --tls-key"
                )
            if not is_loopback_host(host) and protocol != "tls":
                raise ValueError(f"{flag} {endpoint}: a remote link must be TLS (tls/HOST:PORT)")
    if settings.tls:
        for flag, value in (
            ("--tls-ca-file", settings.tls_ca_file),
            ("--tls-cert", settings.tls_cert),
            ("--tls-key", settings.tls_key),
        ):
            if not value:
                raise ValueError(f"a tls/ endpoint needs {flag} (mutual TLS: CA, cert and key)")
    if not settings.listen and not settings.connect:
        raise ValueError("give --listen or --connect")


def zenoh_config(settings: LinkSettings) -> dict:
    """The session's Zenoh configuration (JSON5 as a dict): its endpoints only, no
    multicast or gossip scouting, and the TLS files when an endpoint is ``tls/``."""
    check_endpoints(settings)
    config = {
        "mode": settings.mode,
        "listen": {"endpoints": list(settings.listen)},
        "connect": {"endpoints": list(settings.connect)},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    }
    if settings.tls:
        config["transport"] = {
            "link": {
                "tls": {
                    "root_ca_certificate": settings.tls_ca_file,
                    "listen_private_key": settings.tls_key,
                    "listen_certificate": settings.tls_cert,
                    "connect_private_key": settings.tls_key,
                    "connect_certificate": settings.tls_cert,
                    "enable_mtls": True,
                    "verify_name_on_connect": True,
                }
            }
        }
    return config


def open_session(settings: LinkSettings, wait_s: float = 0.0) -> zenoh.Session:
    """A Zenoh session of ``settings``; a client retries for ``wait_s`` seconds while no
    peer answers.

    Raises
    ------
    ValueError
        An endpoint in use or that nobody answers, in one line.
    """
    config = zenoh.Config.from_json5(json.dumps(zenoh_config(settings)))
    deadline = time.monotonic() + wait_s
    while True:
        try:
            return zenoh.open(config)
        except zenoh.ZError as err:
            text = str(err)
            if "Address already in use" in text:
                raise ValueError(
                    f"--listen {', '.join(settings.listen)}: address in use"
                ) from None
            if time.monotonic() >= deadline:
                where = ", ".join((*settings.listen, *settings.connect))
                raise ValueError(
                    f"cannot open the link at {where}: {text.split(' at ')[0]}"
                ) from None
            time.sleep(0.1)


def attachment(sequence: int, gid: bytes) -> bytes:
    """rmw_zenoh's attachment of a sample: sequence number and source timestamp (int64,
    little-endian; ns of the wall clock) and the publisher's 16-byte GID."""
    return struct.pack("<qq", sequence, time.time_ns()) + gid


@dataclass
class Message:
    """A received sample: the topic (by its name in :data:`TOPICS`), its CDR bytes, and
    when it arrived (``time.monotonic()``)."""

    topic: str
    data: bytes
    arrived_s: float


class Link:
    """One Zenoh session: publishes and subscribes the topic map's topics.

    Parameters
    ----------
    settings : the endpoints (:class:`LinkSettings`).
    names : topic → its name on the link (:func:`~mmvs_drake.bridge.topics.topic_names`).
    domain_id : the ROS 2 domain of the key expressions.
    wait_s : how long a client waits for the peer it connects to.
    """

    def __init__(
        self,
        settings: LinkSettings,
        names: dict[str, str] | None = None,
        domain_id: int = 0,
        wait_s: float = 0.0,
    ):
        self.names = names or {name: name for name in TOPICS}
        self.domain_id = domain_id
        self.session = open_session(settings, wait_s)
        self._publishers: dict[str, tuple] = {}
        self._subscribers = []

    def _key(self, topic: str, any_hash: bool = False) -> str:
        return key_expr(self.names[topic], TOPICS[topic].type, self.domain_id, any_hash)

    def _publisher(self, topic: str):
        if topic not in self._publishers:
            key = self._key(topic)
            gid = hashlib.blake2b(f"{self.session.info.zid()}{key}".encode(), digest_size=16)
            # Reliable and never dropped: a full queue blocks the put (a burst of a
            # step's messages would overflow a dropping queue).
            publisher = self.session.declare_publisher(
                key, congestion_control=zenoh.CongestionControl.BLOCK
            )
            self._publishers[topic] = (publisher, itertools.count(1), gid.digest())
        return self._publishers[topic]

    def publish(self, topic: str, data: bytes) -> None:
        """Put ``data`` (CDR) on ``topic``, with rmw_zenoh's attachment."""
        publisher, sequence, gid = self._publisher(topic)
        publisher.put(data, attachment=attachment(next(sequence), gid))

    def declare(self, topics) -> None:
        """Declare the publishers of ``topics`` now (a subscriber can match them)."""
        for topic in topics:
            self._publisher(topic)

    def subscribe(self, topics, ordered: bool = True) -> Inbox:
        """An :class:`Inbox` of the samples of ``topics``, queued in Zenoh (no Python runs
        on its threads). ``ordered``: one subscriber of the domain's key expressions
        (``<domain>/**``, remote samples only), so the samples of all topics keep the
        order they were sent in; else one subscriber per topic (a ``<domain>/**``
        subscriber matches every publisher of the session too)."""
        wire = {}
        for topic in topics:
            name = self.names[topic].strip("/")
            wire[f"{self.domain_id}/{name}/{dds_type_name(TOPICS[topic].type)}"] = topic
        keys = [f"{self.domain_id}/**"] if ordered else [self._key(t, True) for t in topics]
        handlers = []
        for key in keys:
            subscriber = self.session.declare_subscriber(
                key, zenoh.handlers.FifoChannel(1 << 16), allowed_origin=zenoh.Locality.REMOTE
            )
            self._subscribers.append(subscriber)
            handlers.append(subscriber.handler)
        return Inbox(handlers, wire)

    def has_subscriber(self, topic: str) -> bool:
        """Whether a subscriber anywhere matches ``topic``'s publisher."""
        return bool(self._publisher(topic)[0].matching_status.matching)

    def close(self) -> None:
        for subscriber in self._subscribers:
            subscriber.undeclare()
        self.session.close()


@dataclass
class LinkFaults:
    """Faults of a link for tests: each message is delayed by ``delay_s`` and dropped with
    probability ``drop_probability`` (seeded by ``seed``)."""

    delay_s: float = 0.0
    drop_probability: float = 0.0
    seed: int = 0
    _rng: np.random.Generator = field(init=False, repr=False)
    _lock: threading.Lock = field(init=False, repr=False, default_factory=threading.Lock)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.delay_s) and self.delay_s >= 0):
            raise ValueError(f"--link-delay must be >= 0 s, got {self.delay_s!r}")
        if not 0 <= self.drop_probability < 1:
            raise ValueError(f"--link-drop must be in [0, 1), got {self.drop_probability!r}")
        self._rng = np.random.default_rng(self.seed)

    @property
    def active(self) -> bool:
        return self.delay_s > 0 or self.drop_probability > 0

    def dropped(self) -> bool:
        """Draw whether the next message is lost (from any thread)."""
        if self.drop_probability <= 0:
            return False
        with self._lock:
            return bool(self._rng.random() < self.drop_probability)


class DelayLine:
    """Runs each submitted call ``delay_s`` after its submission, in order, on a thread."""

    def __init__(self, delay_s: float):
        self.delay_s = delay_s
        self._heap: list = []
        self._count = itertools.count()
        self._wake = threading.Condition()
        self._stopped = False
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def submit(self, call: Callable[[], None]) -> None:
        with self._wake:
            due = time.monotonic() + self.delay_s
            heapq.heappush(self._heap, (due, next(self._count), call))
            self._wake.notify()

    def _run(self) -> None:
        while True:
            with self._wake:
                while not self._stopped and (
                    not self._heap or self._heap[0][0] > time.monotonic()
                ):
                    timeout = self._heap[0][0] - time.monotonic() if self._heap else None
                    self._wake.wait(timeout)
                if self._stopped:
                    return
                _, _, call = heapq.heappop(self._heap)
            call()

    def stop(self) -> None:
        with self._wake:
            self._stopped = True
            self._wake.notify()
        self._thread.join(timeout=5)


class FaultyLink:
    """A :class:`Link` whose messages, both ways, suffer :class:`LinkFaults`."""

    def __init__(self, link: Link, faults: LinkFaults):
        self.link, self.faults = link, faults
        self.names = link.names
        self._line = DelayLine(faults.delay_s) if faults.delay_s > 0 else None
        self.dropped = 0

    def _through(self, call: Callable[[], None]) -> None:
        if self.faults.dropped():
            self.dropped += 1
        elif self._line is not None:
            self._line.submit(call)
        else:
            call()

    def publish(self, topic: str, data: bytes) -> None:
        self._through(lambda: self.link.publish(topic, data))

    def subscribe(self, topics, ordered: bool = True) -> Inbox:
        """The link's :class:`Inbox`, its messages dropped and delayed by the faults."""
        return FaultyInbox(self.link.subscribe(topics, ordered), self)

    def declare(self, topics) -> None:
        self.link.declare(topics)

    def has_subscriber(self, topic: str) -> bool:
        return self.link.has_subscriber(topic)

    def close(self) -> None:
        if self._line is not None:
            self._line.stop()
        self.link.close()


class Inbox:
    """The received samples of a subscriber, as :class:`Message`\\ s in arrival order.

    Parameters
    ----------
    handlers : the subscribers' Zenoh channels.
    wire : ``<domain>/<topic>/<DDS type>`` → the topic (samples of other keys are
        skipped).
    """

    #: How often a waiting :meth:`drain` looks again (s).
    POLL_S = 2e-4

    def __init__(self, handlers: list, wire: dict[str, str]):
        self._handlers, self._wire = handlers, wire
        self.skipped = 0

    def _pull(self) -> list[Message]:
        messages = []
        for handler in self._handlers:
            while (sample := handler.try_recv()) is not None:
                topic = self._wire.get(str(sample.key_expr).rpartition("/")[0])
                if topic is None:
                    self.skipped += 1
                    continue
                messages.append(Message(topic, sample.payload.to_bytes(), time.monotonic()))
        return messages

    def drain(self, timeout_s: float | None = None) -> list[Message]:
        """Every message waiting; with ``timeout_s``, wait up to that long for one."""
        deadline = time.monotonic() + (timeout_s or 0.0)
        while True:
            messages = self._pull()
            if messages or timeout_s is None or time.monotonic() >= deadline:
                return messages
            time.sleep(self.POLL_S)


class FaultyInbox:
    """An :class:`Inbox` whose messages :class:`LinkFaults` drop and delay."""

    def __init__(self, inbox: Inbox, link: FaultyLink):
        self._inbox, self._link = inbox, link
        self._held: list[Message] = []

    def drain(self, timeout_s: float | None = None) -> list[Message]:
        deadline = time.monotonic() + (timeout_s or 0.0)
        delay = self._link.faults.delay_s
        while True:
            for message in self._inbox.drain():
                if self._link.faults.dropped():
                    self._link.dropped += 1
                else:
                    self._held.append(message)
            now = time.monotonic()
            due = [m for m in self._held if m.arrived_s + delay <= now]
            if due:
                self._held = self._held[len(due) :]
                return [Message(m.topic, m.data, now) for m in due]
            if timeout_s is None or now >= deadline:
                return []
            time.sleep(Inbox.POLL_S)
