"""Transports (UDP client like ArduPilot SITL, UDP server, TCP client/server) and fault
injection (drop, duplicate, delay) on both directions of the link, with a seeded RNG."""

from __future__ import annotations

import heapq
import random
import select
import socket
from dataclasses import dataclass


@dataclass
class Faults:
    drop: float = 0.0  # probability a packet is lost
    dup: float = 0.0  # probability a packet is delivered twice
    delay_ms: float = 0.0  # added latency
    direction: str = "both"  # both | in | out

    def applies(self, d: str) -> bool:
        return self.direction == "both" or self.direction == d


class FaultInjector:
    """Decides the fate of each packet: a list of delivery times (empty = dropped).

    Pure and seeded, so tests can check that the drop rate is honoured.
    """

    def __init__(self, faults: Faults, seed: int | None = None):
        self.f = faults
        self.rng = random.Random(seed)
        self.stats = {"in": [0, 0, 0], "out": [0, 0, 0]}  # packets, dropped, duplicated

    def fate(self, direction: str, now_ms: float) -> list[float]:
        st = self.stats[direction]
        st[0] += 1
        if not self.f.applies(direction):
            return [now_ms]
        if self.f.drop > 0 and self.rng.random() < self.f.drop:
            st[1] += 1
            return []
        t = now_ms + self.f.delay_ms
        if self.f.dup > 0 and self.rng.random() < self.f.dup:
            st[2] += 1
            return [t, t]
        return [t]


class Transport:
    """Base: raw byte send/receive on a non-blocking socket."""

    sock: socket.socket | None = None

    def fileno(self):
        return self.sock.fileno() if self.sock else -1

    def send_raw(self, data: bytes) -> None:
        raise NotImplementedError

    def recv_raw(self) -> list[bytes]:
        raise NotImplementedError

    def local_address(self):
        return self.sock.getsockname() if self.sock else None

    def close(self):
        if self.sock:
            self.sock.close()
            self.sock = None


class UdpClient(Transport):
    """Sends to host:port from its own (connected) socket, like ArduPilot SITL's udpclient:
    only the peer's replies to that source port are received."""

    def __init__(self, host: str, port: int, bind: tuple[str, int] = ("0.0.0.0", 0)):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(bind)
        self.sock.connect((host, port))
        self.sock.setblocking(False)

    def send_raw(self, data):
        try:
            self.sock.send(data)
        except (ConnectionRefusedError, BlockingIOError, OSError):
            pass  # nobody listening yet: UDP, keep going

    def recv_raw(self):
        out = []
        while True:
            try:
                out.append(self.sock.recv(65535))
            except (BlockingIOError, InterruptedError):
                return out
            except ConnectionRefusedError:
                continue
            except OSError:
                return out


class UdpServer(Transport):
    """Listens on host:port and replies to whoever sent last (like MAVProxy's udpin)."""

    def __init__(self, host: str, port: int):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self.peer = None

    def send_raw(self, data):
        if self.peer is not None:
            try:
                self.sock.sendto(data, self.peer)
            except OSError:
                pass

    def recv_raw(self):
        out = []
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:
                return out
            self.peer = addr
            out.append(data)


class TcpClient(Transport):
    """TCP client; reconnects when the connection drops (byte stream: faults act on writes)."""

    def __init__(self, host: str, port: int):
        self.addr = (host, port)
        self.sock = None
        self._last_try = 0.0
        self._connect()

    def _connect(self):
        import time
        now = time.monotonic()
        if now - self._last_try < 1.0 and self._last_try:
            return
        self._last_try = now
        try:
            s = socket.create_connection(self.addr, timeout=0.5)
            s.setblocking(False)
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.sock = s
        except OSError:
            self.sock = None

    def fileno(self):
        if self.sock is None:
            self._connect()
        return super().fileno()

    def send_raw(self, data):
        if self.sock is None:
            return
        try:
            self.sock.sendall(data)
        except OSError:
            self.close()

    def recv_raw(self):
        if self.sock is None:
            return []
        out = []
        while True:
            try:
                d = self.sock.recv(65535)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:
                self.close()
                return out
            if not d:
                self.close()
                return out
            out.append(d)


class TcpServer(Transport):
    """Accepts one GCS connection at a time on host:port."""

    def __init__(self, host: str, port: int):
        self.lsock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.lsock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.lsock.bind((host, port))
        self.lsock.listen(1)
        self.lsock.setblocking(False)
        self.sock = None

    def fileno(self):
        return self.sock.fileno() if self.sock else self.lsock.fileno()

    def local_address(self):
        return self.lsock.getsockname()

    def send_raw(self, data):
        if self.sock is None:
            return
        try:
            self.sock.sendall(data)
        except OSError:
            self.sock.close()
            self.sock = None

    def recv_raw(self):
        if self.sock is None:
            try:
                c, _ = self.lsock.accept()
                c.setblocking(False)
                self.sock = c
            except (BlockingIOError, OSError):
                return []
        out = []
        while True:
            try:
                d = self.sock.recv(65535)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:
                d = b""
            if not d:
                self.sock.close()
                self.sock = None
                return out
            out.append(d)

    def close(self):
        super().close()
        self.lsock.close()


class SerialPort(Transport):
    """A serial device (a telemetry radio's port, or one end of a pty pair such as socat
    makes): raw mode at `baud`, non-blocking; a byte stream like TCP."""

    def __init__(self, path: str, baud: int):
        import os
        import stat
        import termios
        import tty
        # O_NONBLOCK first: a FIFO or a device without carrier must not hang the open.
        fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        if not stat.S_ISCHR(os.fstat(fd).st_mode):
            os.close(fd)
            raise ValueError(f"serial:{path}: not a character device")
        tty.setraw(fd)
        attrs = termios.tcgetattr(fd)
        speed = getattr(termios, f"B{baud}", None)
        if speed is None:
            os.close(fd)
            raise ValueError(f"serial:{path}: unsupported baud rate {baud}")
        attrs[4] = attrs[5] = speed
        termios.tcsetattr(fd, termios.TCSANOW, attrs)
        self.fd, self.path = fd, path

    def fileno(self):
        return self.fd if self.fd is not None else -1

    def local_address(self):
        return self.path

    def send_raw(self, data):
        import os
        view = memoryview(data)
        while view and self.fd is not None:
            try:
                view = view[os.write(self.fd, view):]
            except BlockingIOError:
                select.select([], [self.fd], [], 0.05)
            except OSError:
                return  # the other end is gone: like UDP, keep going

    def recv_raw(self):
        import os
        out = []
        while self.fd is not None:
            try:
                d = os.read(self.fd, 65535)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:
                return out  # EIO while the pty's other end is closed
            if not d:
                return out
            out.append(d)
        return out

    def close(self):
        import os
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


def open_transport(url: str, bind_port: int = 0) -> Transport:
    """udp:HOST:PORT (client, own source port `bind_port` or ephemeral), udpin:HOST:PORT,
    tcp:HOST:PORT (client), tcpin:HOST:PORT (server), serial:PATH[:BAUD] (57600 when not
    given)."""
    scheme, _, rest = url.partition(":")
    if scheme == "serial":
        path, _, baud = rest.rpartition(":")
        if not path or not baud.isdigit():
            path, baud = rest, "57600"
        return SerialPort(path, int(baud))
    if not rest:
        scheme, rest = "udp", url
    host, _, port = rest.rpartition(":")
    host = host or "127.0.0.1"
    port = int(port)
    if scheme in ("udp", "udpout", "udpclient"):
        return UdpClient(host, port, ("0.0.0.0", bind_port))
    if scheme == "udpin":
        return UdpServer(host, port)
    if scheme in ("tcp", "tcpout"):
        return TcpClient(host, port)
    if scheme == "tcpin":
        return TcpServer(host, port)
    raise ValueError(f"unknown link scheme {scheme!r} (udp, udpin, tcp, tcpin, serial)")


class Link:
    """A transport with fault injection in both directions; timing by the caller's clock."""

    def __init__(self, transport: Transport, faults: Faults | None = None, seed: int | None = None):
        self.t = transport
        self.inj = FaultInjector(faults or Faults(), seed)
        self._q_out: list[tuple[float, int, bytes]] = []
        self._q_in: list[tuple[float, int, bytes]] = []
        self._n = 0

    def _push(self, q, t, data):
        self._n += 1
        heapq.heappush(q, (t, self._n, data))

    def send(self, data: bytes, now_ms: float):
        for t in self.inj.fate("out", now_ms):
            if t <= now_ms:
                self.t.send_raw(data)
            else:
                self._push(self._q_out, t, data)

    def poll(self, now_ms: float) -> list[bytes]:
        """Flush due outgoing packets; return incoming packets due now."""
        while self._q_out and self._q_out[0][0] <= now_ms:
            self.t.send_raw(heapq.heappop(self._q_out)[2])
        for data in self.t.recv_raw():
            for t in self.inj.fate("in", now_ms):
                self._push(self._q_in, t, data)
        out = []
        while self._q_in and self._q_in[0][0] <= now_ms:
            out.append(heapq.heappop(self._q_in)[2])
        return out

    def next_deadline(self) -> float | None:
        ts = [q[0][0] for q in (self._q_out, self._q_in) if q]
        return min(ts) if ts else None

    def wait(self, timeout_s: float):
        fd = self.t.fileno()
        if fd < 0:
            import time
            time.sleep(max(timeout_s, 0.0))
            return
        try:
            select.select([fd], [], [], max(timeout_s, 0.0))
        except (InterruptedError, ValueError, OSError):
            pass

    def close(self):
        self.t.close()
