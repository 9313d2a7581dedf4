"""The socket transports, in-process on loopback."""

import importlib.util
import os
import socket
import time
import tty

import pytest

from rendezvous_sitl.link import Link, open_transport


def _poll(link, n=1, timeout=2.0):
    got, end = [], time.monotonic() + timeout
    while len(got) < n and time.monotonic() < end:
        link.wait(0.05)
        got += link.poll(time.monotonic() * 1000)
    return got


def test_udp_client_is_connected_to_the_gcs_port():
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(2)
    link = Link(open_transport(f"udp:127.0.0.1:{gcs.getsockname()[1]}"))
    link.send(b"hello", 0)
    data, addr = gcs.recvfrom(100)
    assert data == b"hello" and addr[1] == link.t.local_address()[1]
    gcs.sendto(b"reply", addr)
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other.sendto(b"stranger", ("127.0.0.1", addr[1]))  # not from the connected peer: filtered
    assert _poll(link) == [b"reply"]
    for s in (gcs, other):
        s.close()
    link.close()


def test_udpin_replies_to_last_sender():
    link = Link(open_transport("udpin:127.0.0.1:0"))
    port = link.t.local_address()[1]
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.settimeout(2)
    gcs.sendto(b"hi", ("127.0.0.1", port))
    assert _poll(link) == [b"hi"]
    link.send(b"back", 0)
    assert gcs.recvfrom(100)[0] == b"back"
    gcs.close()
    link.close()


def test_tcp_server_and_client():
    srv = Link(open_transport("tcpin:127.0.0.1:0"))
    port = srv.t.local_address()[1]
    cli = Link(open_transport(f"tcp:127.0.0.1:{port}"))
    cli.send(b"abc", 0)
    assert b"".join(_poll(srv)) == b"abc"
    srv.send(b"xyz", 0)
    assert b"".join(_poll(cli)) == b"xyz"
    cli.close()
    srv.close()


def test_serial_port_on_a_pty_pair_moves_bytes_both_ways():
    master, slave = os.openpty()
    tty.setraw(master)
    link = Link(open_transport(f"serial:{os.ttyname(slave)}:57600"))
    try:
        # A frame's worth of bytes, in pieces: a stream, as over TCP.
        data = bytes(range(256)) * 4
        link.send(data, 0)
        got = b""
        end = time.monotonic() + 2
        while len(got) < len(data) and time.monotonic() < end:
            try:
                got += os.read(master, 65535)
            except BlockingIOError:
                time.sleep(0.01)
        assert got == data
        os.write(master, b"from the gcs")
        assert b"".join(_poll(link)) == b"from the gcs"
    finally:
        link.close()
        os.close(master)
        os.close(slave)


def test_serial_url_needs_a_character_device(tmp_path):
    plain = tmp_path / "not-a-port"
    plain.write_bytes(b"")
    with pytest.raises(ValueError, match="not a character device"):
        open_transport(f"serial:{plain}:57600")
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(ValueError, match="not a character device"):
        open_transport(f"serial:{fifo}")  # opened without blocking, then refused


def test_launcher_gives_each_uav_its_own_gcs_address():
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    spec = importlib.util.spec_from_file_location("launch", os.path.join(here, "launch.py"))
    launch = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(launch)
    mission = os.path.join(os.path.dirname(here), "missions", "paper-3uav.toml")
    a = launch.parser().parse_args([mission, "--gcs", "udp:127.0.0.1:9", "--gcs-for", "uav2=serial:/dev/ttyUSB1:57600"])
    a.extra = []
    gcs = {uav: cmd[cmd.index("--gcs") + 1] for uav, cmd in launch.stub_commands(a)}
    assert gcs == {"uav1": "udp:127.0.0.1:9", "uav2": "serial:/dev/ttyUSB1:57600", "uav3": "udp:127.0.0.1:9"}
    for bad in ("uav2", "uav9=tcp:127.0.0.1:1", "uav2="):
        a = launch.parser().parse_args([mission, "--gcs-for", bad])
        a.extra = []
        with pytest.raises(SystemExit):
            launch.stub_commands(a)
