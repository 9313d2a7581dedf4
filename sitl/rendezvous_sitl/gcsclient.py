"""A minimal MAVLink 2 ground station for tests and the ArduPlane harness.

One socket: a UDP port the aircraft send to (several aircraft, each replied to at its own
source address, like a GCS behind `udpin`), or a TCP client to one aircraft's SERIAL0. It
decodes with the stub's codec (so MAVLink-2 extension fields such as `opaque_id` are
read), keeps every aircraft's latest simulated clock (`time_boot_ms`) and offers the few
exchanges a GCS needs: commands with their ACK, mission upload and download, parameter
reads. Every wait has a wall-clock deadline and returns None (or raises `GcsTimeout`) on
expiry; nothing here sleeps to synchronise.
"""

from __future__ import annotations

import select
import socket
import time
from collections import defaultdict, deque

from .mav import Codec, MissionCount, mavlink as C

GCS_SYSID, GCS_COMPID = 255, 190


class GcsTimeout(Exception):
    """A wait ran past its deadline; the message says what was waited for."""


class Gcs:
    def __init__(self, sock: socket.socket, tcp: bool, sysid: int = GCS_SYSID, compid: int = GCS_COMPID):
        self.sock = sock
        self.tcp = tcp
        self.codec = Codec(sysid, compid)
        self.sysid, self.compid = sysid, compid
        self.peers: dict[int, tuple] = {}  # vehicle sysid -> source address (UDP)
        self.boot_ms: dict[int, int] = {}  # vehicle sysid -> latest time_boot_ms seen
        self.wall_of_boot: dict[int, float] = {}  # wall time (monotonic) of that sample
        self.backlog: deque = deque()  # received, not yet returned by next()
        self.log: list | None = None  # when a list: every received (wall_s, msg) is appended
        self.counts: dict[int, dict[str, int]] = defaultdict(lambda: defaultdict(int))

    # -- construction ----------------------------------------------------------------
    @classmethod
    def udp_listen(cls, host: str = "127.0.0.1", port: int = 0, **kw) -> "Gcs":
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind((host, port))
        s.setblocking(False)
        return cls(s, False, **kw)

    @classmethod
    def tcp_connect(cls, host: str, port: int, timeout: float = 10.0, **kw) -> "Gcs":
        """Connect to an aircraft's TCP server (ArduPilot SITL SERIAL0), retrying until
        `timeout` while the server is not up yet."""
        end = time.monotonic() + timeout
        while True:
            try:
                s = socket.create_connection((host, port), timeout=1.0)
                break
            except OSError:
                if time.monotonic() >= end:
                    raise
                select.select([], [], [], 0.1)  # the server is not listening yet: poll again
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        s.setblocking(False)
        return cls(s, True, **kw)

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def close(self):
        try:
            self.sock.close()
        except OSError:
            pass

    # -- receiving -------------------------------------------------------------------
    def _read_socket(self, timeout: float) -> bool:
        r, _, _ = select.select([self.sock], [], [], max(timeout, 0.0))
        if not r:
            return False
        got = False
        while True:
            try:
                if self.tcp:
                    data, addr = self.sock.recv(65536), None
                    if not data:
                        raise ConnectionError("the aircraft closed the TCP connection")
                else:
                    data, addr = self.sock.recvfrom(65536)
            except (BlockingIOError, InterruptedError):
                return got
            except ConnectionRefusedError:
                continue
            now = time.monotonic()
            for m in self.codec.decode(data):
                got = True
                src = m.get_srcSystem()
                if addr is not None and m.get_srcComponent() == 1:
                    self.peers[src] = addr
                m._wall = now
                m._addr = addr
                tb = getattr(m, "time_boot_ms", None)
                if tb is not None and isinstance(tb, int) and m.get_type() != "TIMESYNC":
                    self.boot_ms[src] = tb
                    self.wall_of_boot[src] = now
                self.counts[src][m.get_type()] += 1
                if self.log is not None:
                    self.log.append((now, m))
                self.backlog.append(m)
            if self.tcp:
                return got

    def next(self, timeout: float):
        """The next received message, or None after `timeout` wall seconds."""
        end = time.monotonic() + timeout
        while not self.backlog:
            left = end - time.monotonic()
            if left <= 0 or (not self._read_socket(left) and time.monotonic() >= end):
                break
        return self.backlog.popleft() if self.backlog else None

    def wait(self, pred, timeout: float, what: str | None = None):
        """The first message satisfying `pred` within `timeout` wall seconds; None (or
        GcsTimeout naming `what`, if given) otherwise. Other messages are consumed."""
        end = time.monotonic() + timeout
        while True:
            left = end - time.monotonic()
            if left <= 0:
                break
            m = self.next(left)
            if m is not None and pred(m):
                return m
        if what:
            raise GcsTimeout(f"timed out after {timeout:g} s waiting for {what}")
        return None

    def collect(self, seconds: float, pred=lambda m: True) -> list:
        """Every message satisfying `pred` for `seconds` wall seconds."""
        out = []
        end = time.monotonic() + seconds
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return out
            m = self.next(left)
            if m is not None and pred(m):
                out.append(m)

    def drain(self):
        """Discard what has arrived so far."""
        while self._read_socket(0.0):
            pass
        self.backlog.clear()

    def sim_time(self, sysid: int) -> float | None:
        """The aircraft's simulated clock (s), extrapolated from its last sample at wall rate 1
        (callers that know the speedup scale it themselves)."""
        t = self.boot_ms.get(sysid)
        return None if t is None else t / 1000.0

    # -- sending ---------------------------------------------------------------------
    def send(self, msg, sysid: int | None = None):
        buf = self.codec.encode(msg)
        if self.tcp:
            self.sock.setblocking(True)
            try:
                self.sock.sendall(buf)
            finally:
                self.sock.setblocking(False)
            return
        if sysid is None:
            if len(self.peers) != 1:
                raise ValueError("several aircraft on this port: name the sysid")
            sysid = next(iter(self.peers))
        addr = self.peers.get(sysid)
        if addr is None:
            raise ValueError(f"no aircraft with sysid {sysid} heard yet")
        self.sock.sendto(buf, addr)

    # -- exchanges -------------------------------------------------------------------
    def heartbeat(self, sysid: int, timeout: float):
        return self.wait(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == sysid
                         and m.get_srcComponent() == 1, timeout)

    def send_gcs_heartbeat(self, sysid: int | None = None):
        self.send(C.MAVLink_heartbeat_message(C.MAV_TYPE_GCS, C.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3), sysid)

    def command_long(self, sysid: int, cmd: int, params=(), timeout: float = 2.0, tries: int = 3,
                     collect=None):
        """Send COMMAND_LONG until its COMMAND_ACK arrives; returns the ACK or None. With
        `collect` (a list), every other message received meanwhile is appended to it."""
        p = list(params) + [0.0] * (7 - len(params))
        for attempt in range(tries):
            self.send(C.MAVLink_command_long_message(sysid, 1, cmd, attempt, *p), sysid)
            end = time.monotonic() + timeout
            while True:
                left = end - time.monotonic()
                if left <= 0:
                    break
                m = self.next(left)
                if m is None:
                    break
                if (m.get_type() == "COMMAND_ACK" and m.command == cmd and m.get_srcSystem() == sysid):
                    return m
                if collect is not None:
                    collect.append(m)
        return None

    def command_int(self, sysid: int, cmd: int, frame: int, params=(), x=0, y=0, z=0.0, timeout: float = 2.0,
                    tries: int = 3):
        p = list(params) + [0.0] * (4 - len(params))
        for _ in range(tries):
            self.send(C.MAVLink_command_int_message(sysid, 1, frame, cmd, 0, 0, *p, x, y, z), sysid)
            m = self.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd
                          and m.get_srcSystem() == sysid, timeout)
            if m is not None:
                return m
        return None

    def param_read(self, sysid: int, name: str, timeout: float = 1.5, tries: int = 3, index: int = -1):
        """PARAM_REQUEST_READ by name (index -1) or by index; the PARAM_VALUE or None."""
        for _ in range(tries):
            self.send(C.MAVLink_param_request_read_message(sysid, 1, name.encode(), index), sysid)
            m = self.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.get_srcSystem() == sysid
                          and (m.param_index == index if index != -1 else param_name(m) == name), timeout)
            if m is not None:
                return m
        return None

    def param_set(self, sysid: int, name: str, value: float, ptype: int = C.MAV_PARAM_TYPE_REAL32,
                  timeout: float = 1.5, tries: int = 3):
        for _ in range(tries):
            self.send(C.MAVLink_param_set_message(sysid, 1, name.encode(), float(value), ptype), sysid)
            m = self.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.get_srcSystem() == sysid
                          and param_name(m) == name, timeout)
            if m is not None:
                return m
        return None

    def upload(self, sysid: int, items: list, timeout: float = 10.0, transcript=None):
        """Upload `items` (MISSION_ITEM_INT messages); returns the final MISSION_ACK or None.
        `transcript` (a list) receives every MISSION_REQUEST(_INT)/MISSION_ACK in order."""
        self.send(MissionCount(sysid, 1, len(items), 0, 0), sysid)
        end = time.monotonic() + timeout
        last_sent = time.monotonic()
        while time.monotonic() < end:
            m = self.wait(lambda m: m.get_srcSystem() == sysid
                          and m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"),
                          min(1.0, end - time.monotonic()))
            if m is None:
                if time.monotonic() - last_sent > 2.0:
                    return None
                continue
            if transcript is not None:
                transcript.append(m)
            if m.get_type() == "MISSION_ACK":
                return m
            if 0 <= m.seq < len(items):
                self.send(items[m.seq], sysid)
                last_sent = time.monotonic()
        return None

    def download(self, sysid: int, use_int: bool = True, timeout: float = 5.0):
        """MISSION_REQUEST_LIST, then every item; returns (MISSION_COUNT, [items]) or None."""
        self.send(C.MAVLink_mission_request_list_message(sysid, 1, 0), sysid)
        cnt = self.wait(lambda m: m.get_type() == "MISSION_COUNT" and m.get_srcSystem() == sysid, timeout)
        if cnt is None:
            return None
        items = []
        want = "MISSION_ITEM_INT" if use_int else "MISSION_ITEM"
        for seq in range(cnt.count):
            got = None
            for _ in range(3):
                if use_int:
                    self.send(C.MAVLink_mission_request_int_message(sysid, 1, seq, 0), sysid)
                else:
                    self.send(C.MAVLink_mission_request_message(sysid, 1, seq, 0), sysid)
                got = self.wait(lambda m: m.get_type() == want and m.get_srcSystem() == sysid and m.seq == seq, 1.5)
                if got is not None:
                    break
            if got is None:
                return None
            items.append(got)
        self.send(C.MAVLink_mission_ack_message(sysid, 1, 0, 0), sysid)
        return cnt, items

    def set_mode(self, sysid: int, mode: int, timeout: float = 2.0):
        return self.command_long(sysid, C.MAV_CMD_DO_SET_MODE, [C.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode],
                                 timeout=timeout)

    def arm(self, sysid: int, on: bool = True, timeout: float = 2.0, collect=None):
        return self.command_long(sysid, C.MAV_CMD_COMPONENT_ARM_DISARM, [1.0 if on else 0.0], timeout=timeout,
                                 collect=collect)


def param_name(m) -> str:
    pid = m.param_id
    if isinstance(pid, bytes):
        pid = pid.decode(errors="ignore")
    return pid.rstrip("\x00")


def item_int(sysid: int, seq: int, command: int, frame: int = 6, p=(0.0, 0.0, 0.0, 0.0), lat=0.0, lon=0.0,
             alt=0.0, current: int = 0):
    """A MISSION_ITEM_INT for `sysid` (lat/lon in degrees)."""
    p = list(p) + [0.0] * (4 - len(p))
    return C.MAVLink_mission_item_int_message(sysid, 1, seq, frame, command, current, 1, *p,
                                              int(round(lat * 1e7)), int(round(lon * 1e7)), float(alt), 0)
