"""The socket transports, in-process on loopback."""

import socket
import time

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
