"""The link (mmvs_drake.bridge.transport): its Zenoh configuration keeps to loopback with
scouting off, refuses what the house rule forbids, and carries samples in order, over
TCP or mutual TLS, opening no socket off 127.0.0.1. Every session here is on loopback."""

import json
import os
import socket
import struct
import time

import numpy as np
import psutil
import pytest
import trustme
from paper_robot import PIONEER

from mmvs_drake.bridge import DEFAULT_ENDPOINT, codec
from mmvs_drake.bridge.transport import (
    FaultyLink,
    Link,
    LinkFaults,
    LinkSettings,
    attachment,
    check_endpoints,
    is_loopback_host,
    zenoh_config,
)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_the_configurations_listen_and_connect_on_loopback_with_scouting_off():
    station = zenoh_config(LinkSettings(listen=(DEFAULT_ENDPOINT,)))
    control = zenoh_config(LinkSettings(connect=(DEFAULT_ENDPOINT,)))
    assert (station["mode"], control["mode"]) == ("peer", "client")
    assert station["listen"]["endpoints"] == ["tcp/127.0.0.1:7448"]
    assert control["listen"]["endpoints"] == [] and control["connect"]["endpoints"] == [
        "tcp/127.0.0.1:7448"
    ]
    for config in (station, control):
        assert config["scouting"] == {
            "multicast": {"enabled": False},
            "gossip": {"enabled": False},
        }
        text = json.dumps(config)
        assert "0.0.0.0" not in text and "[::]" not in text and "udp" not in text


def test_off_loopback_needs_remote_and_tls_with_its_files():
    assert all(map(is_loopback_host, ("localhost", "127.0.0.1", "127.8.9.1", "::1")))
    assert not any(map(is_loopback_host, ("0.0.0.0", "10.0.0.5", "robot.example.org", "::")))
    for settings, words in (
        (LinkSettings(listen=("tcp/0.0.0.0:7448",)), "not on loopback; a link off"),
        (LinkSettings(connect=("tcp/10.0.0.5:7448",)), "--remote"),
        (LinkSettings(connect=("tcp/10.0.0.5:7448",), remote=True), "must be TLS"),
        (LinkSettings(connect=("tls/10.0.0.5:7448",), remote=True), "--tls-ca-file"),
        (LinkSettings(listen=("udp/127.0.0.1:7448",)), "give tcp/HOST:PORT"),
        (LinkSettings(listen=("tcp/127.0.0.1:99999",)), "give tcp/HOST:PORT"),
        (LinkSettings(), "--listen or --connect"),
    ):
        with pytest.raises(ValueError, match=words):
            check_endpoints(settings)
    files = {"tls_ca_file": "ca.pem", "tls_cert": "c.pem", "tls_key": "k.pem"}
    remote = LinkSettings(connect=("tls/10.0.0.5:7448",), remote=True, **files)
    tls = zenoh_config(remote)["transport"]["link"]["tls"]
    assert tls["enable_mtls"] and tls["verify_name_on_connect"]
    assert tls["root_ca_certificate"] == "ca.pem" and tls["connect_certificate"] == "c.pem"


def test_the_attachment_is_rmw_zenohs_layout():
    gid = bytes(range(16))
    before = time.time_ns()
    data = attachment(42, gid)
    sequence, stamp = struct.unpack("<qq", data[:16])
    assert len(data) == 32 and sequence == 42 and data[16:] == gid
    assert before <= stamp <= time.time_ns()


def test_faults_drop_about_their_probability_and_refuse_bad_values():
    faults = LinkFaults(drop_probability=0.2, seed=3)
    dropped = np.mean([faults.dropped() for _ in range(20000)])
    assert abs(dropped - 0.2) < 0.01
    for kwargs, flag in (
        ({"delay_s": -1.0}, "--link-delay"),
        ({"drop_probability": 1.0}, "--link-drop"),
    ):
        with pytest.raises(ValueError, match=flag):
            LinkFaults(**kwargs)


def _inet_sockets(pid: int) -> list:
    return psutil.Process(pid).net_connections(kind="inet")


def _exchange(station: Link, control, count: int = 20) -> list:
    """Publish ``count`` odometry and clock messages from the station; what the control
    side's ordered inbox received."""
    inbox = control.subscribe(["/odom", "/clock"])
    deadline = time.monotonic() + 10
    while not station.has_subscriber("/clock") and time.monotonic() < deadline:
        time.sleep(0.01)
    q, v = np.zeros(6), np.zeros(5)
    for k in range(count):
        station.publish("/odom", codec.encode_odometry(k * 0.002, q, v, PIONEER))
        station.publish("/clock", codec.encode_clock(k * 0.002))
    received, quiet = [], 0
    while len(received) < 2 * count and quiet < 3 and time.monotonic() < deadline:
        messages = inbox.drain(timeout_s=0.1)
        received += messages
        quiet = 0 if messages or not received else quiet + 1
    return received


def test_samples_arrive_in_order_and_every_socket_is_on_loopback():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    station = Link(LinkSettings(listen=(endpoint,)))
    control = Link(LinkSettings(connect=(endpoint,)))
    try:
        received = _exchange(station, control)
        sockets = _inet_sockets(os.getpid())
    finally:
        control.close()
        station.close()
    assert [m.topic for m in received] == ["/odom", "/clock"] * 20
    assert [codec.decode_clock(m.data) for m in received[1::2]] == [
        k * 2_000_000 for k in range(20)
    ]
    zenoh = [s for s in sockets if s.laddr and s.laddr.port == int(endpoint.rsplit(":", 1)[1])]
    assert zenoh, sockets  # the station's listener and its accepted connection
    for s in sockets:
        assert s.laddr.ip in ("127.0.0.1", "::1"), s
        assert not s.raddr or s.raddr.ip in ("127.0.0.1", "::1"), s
        assert s.type == socket.SOCK_STREAM, s  # no UDP: no scouting


def test_a_port_in_use_and_no_station_are_one_line_errors():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    station = Link(LinkSettings(listen=(endpoint,)))
    try:
        with pytest.raises(ValueError, match="address in use"):
            Link(LinkSettings(listen=(endpoint,)))
    finally:
        station.close()
    with pytest.raises(ValueError, match="cannot open the link"):
        Link(LinkSettings(connect=(endpoint,)), wait_s=0.2)


@pytest.fixture(scope="module")
def certificates(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tls")
    ca = trustme.CA()
    cert = ca.issue_cert("127.0.0.1", "localhost")
    paths = {name: folder / f"{name}.pem" for name in ("ca", "cert", "key")}
    ca.cert_pem.write_to_path(paths["ca"])
    cert.cert_chain_pems[0].write_to_path(paths["cert"])
    cert.private_key_pem.write_to_path(paths["key"])
    return {name: str(path) for name, path in paths.items()}


def test_a_tls_link_carries_samples_and_refuses_a_peer_without_a_certificate(certificates):
    endpoint = f"tls/127.0.0.1:{free_port()}"
    files = {
        "tls_ca_file": certificates["ca"],
        "tls_cert": certificates["cert"],
        "tls_key": certificates["key"],
    }
    station = Link(LinkSettings(listen=(endpoint,), **files))
    try:
        control = Link(LinkSettings(connect=(endpoint,), **files), wait_s=5)
        try:
            received = _exchange(station, control, count=5)
        finally:
            control.close()
        assert [m.topic for m in received] == ["/odom", "/clock"] * 5
        stranger = LinkSettings(connect=(endpoint,), **{**files, "tls_cert": certificates["ca"]})
        with pytest.raises(ValueError, match="cannot open the link"):
            Link(stranger, wait_s=0.5)
    finally:
        station.close()


def test_a_faulty_link_drops_and_delays_what_it_receives():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    station = Link(LinkSettings(listen=(endpoint,)))
    control = FaultyLink(Link(LinkSettings(connect=(endpoint,))), LinkFaults(0.05, 0.3, seed=1))
    try:
        start = time.monotonic()
        received = _exchange(station, control, count=100)
    finally:
        control.close()
        station.close()
    assert control.dropped + len(received) == 200
    assert 0.2 < control.dropped / 200 < 0.4
    clocks = [codec.decode_clock(m.data) for m in received if m.topic == "/clock"]
    assert clocks == sorted(clocks)
    assert min(m.arrived_s for m in received) >= start + 0.05  # held for the delay
