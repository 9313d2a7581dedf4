"""A small ArduPlane SITL launcher and flight recorder for `compare_flight.py`.

Private to the flight-model comparison (the reusable harness is `sitl/arduplane.py` on its
own branch): start one `arduplane` instance in its own temporary directory with a test
parameter file, talk to it over SERIAL0 (TCP 5760 + 10 x instance), upload a mission that
takes off, flies a lead-in leg and then the test waypoints, and record what it flew:
positions, attitude, airspeed, the mission items it reported reached, and STATUSTEXT.

The binary is found through `ARDUPLANE_BIN`, else the per-user
`~/.local/share/rendezvous/arduplane/arduplane`. Every process started here is killed by its own pid on exit (normal,
exception, SIGTERM/SIGINT), and its directory removed unless `keep_dir`.
"""

from __future__ import annotations

import ctypes
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import ardupilotmega as apm  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(REPO, "sitl"))
from rendezvous_sitl import harness  # noqa: E402
LIVE: set = set()  # the instances running now (stop_all on a signal)
_LIVE_LOCK = threading.Lock()
DEFAULT_HOME = (-35.363261, 149.165230, 584.0, 90.0)
PR_SET_PDEATHSIG = 1
AUTO_MODE = 10


def find_binary() -> str | None:
    """`ARDUPLANE_BIN`, else the per-user `~/.local/share/rendezvous/arduplane/arduplane`
    (see `rendezvous_sitl.harness.user_binary_path`)."""
    env = os.environ.get("ARDUPLANE_BIN")
    if env:
        return env if os.access(env, os.X_OK) else None
    cand = harness.user_binary_path()
    return cand if os.access(cand, os.X_OK) else None


def _pdeathsig():
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except OSError:
        pass


@dataclass
class Sample:
    t: float  # simulated seconds since boot (time_boot_ms)
    lat: float
    lon: float
    alt: float  # m AMSL
    vn: float
    ve: float
    vd: float
    airspeed: float = math.nan  # VFR_HUD (EAS)
    roll: float = math.nan  # rad
    pitch: float = math.nan
    yaw: float = math.nan
    throttle: float = math.nan
    seq: int = -1  # MISSION_CURRENT at the time
    nav_roll: float = math.nan  # NAV_CONTROLLER_OUTPUT: the bank L1 asks for (deg)
    xtrack: float = math.nan  # NAV_CONTROLLER_OUTPUT: cross-track error (m)


@dataclass
class Record:
    home: tuple[float, float, float] | None = None
    samples: list[Sample] = field(default_factory=list)
    reached: list[tuple[int, float]] = field(default_factory=list)  # (seq, t)
    texts: list[tuple[float, str]] = field(default_factory=list)
    current: list[tuple[float, int]] = field(default_factory=list)


class ArduPlane:
    """One SITL instance. Use as a context manager."""

    def __init__(self, instance: int, sysid: int = 1, speedup: float = 10.0, params: dict | None = None,
                 home=DEFAULT_HOME, binary: str | None = None, keep_dir: bool = False):
        if not 10 <= instance <= 19:
            raise ValueError(f"instance {instance}: this tool may only use -I 10..19")
        self.instance, self.sysid, self.speedup = instance, sysid, speedup
        self.params = dict(params or {})
        self.home = home
        self.binary = binary or find_binary()
        if not self.binary:
            raise FileNotFoundError("ArduPlane SITL binary not found: set ARDUPLANE_BIN")
        self.keep_dir = keep_dir
        self.proc: subprocess.Popen | None = None
        self.dir: str | None = None
        self.mav = None
        self.rec = Record()
        self.last_t = 0.0
        self._att = None
        self._hud = None
        self._nav = None
        self._cur = -1

    # -- process --------------------------------------------------------------------------
    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()

    def start(self):
        self.dir = tempfile.mkdtemp(prefix=f"apguide-I{self.instance}-")
        parm_dir = os.path.dirname(self.binary)
        extra = os.path.join(self.dir, "extra.parm")
        with open(extra, "w") as f:
            for k, v in {"SERIAL0_BAUD": 921, **self.params}.items():
                f.write(f"{k} {v}\n")
        lat, lon, alt, hdg = self.home
        cmd = [self.binary, "--model", "plane", "--speedup", str(self.speedup), "-I", str(self.instance),
               "--sysid", str(self.sysid), "-w", "--home", f"{lat},{lon},{alt},{hdg}",
               "--defaults", f"{os.path.join(parm_dir, 'plane.parm')},{extra}",
               "--serial0", "tcp:0", "--serial1", "none", "--serial2", "none"]
        self.log = open(os.path.join(self.dir, "arduplane.log"), "wb")
        self.proc = subprocess.Popen(cmd, cwd=self.dir, stdout=self.log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, preexec_fn=_pdeathsig)
        with _LIVE_LOCK:
            LIVE.add(self)
        port = 5760 + 10 * self.instance
        end = time.monotonic() + 20
        while True:
            if self.proc.poll() is not None:
                raise RuntimeError(f"arduplane exited with {self.proc.returncode}; see {self.dir}/arduplane.log")
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                    break
            except OSError:
                if time.monotonic() > end:
                    raise TimeoutError(f"arduplane -I {self.instance}: no TCP server on {port}")
                time.sleep(0.2)
        # the probe connection above was accepted and closed; SITL accepts a new one
        self.mav = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255, source_component=190,
                                              dialect="ardupilotmega", autoreconnect=True)

    def stop(self):
        if self.mav is not None:
            try:
                self.mav.close()
            except OSError:
                pass
            self.mav = None
        if self.proc is not None:
            if self.proc.poll() is None:
                self.proc.terminate()
                try:
                    self.proc.wait(3)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    self.proc.wait(3)
            self.proc = None
        if getattr(self, "log", None):
            self.log.close()
            self.log = None
        if self.dir and not self.keep_dir:
            shutil.rmtree(self.dir, ignore_errors=True)
            self.dir = None
        with _LIVE_LOCK:
            LIVE.discard(self)

    def kill(self):
        """From a signal handler: end the process at once and remove its directory."""
        proc, d = self.proc, self.dir
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait(3)
        if d and not self.keep_dir:
            shutil.rmtree(d, ignore_errors=True)

    # -- link -------------------------------------------------------------------------------
    def _handle(self, m):
        t = m.get_type()
        if t == "GLOBAL_POSITION_INT":
            self.last_t = m.time_boot_ms / 1000.0
            s = Sample(self.last_t, m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0, m.vx / 100.0, m.vy / 100.0,
                       m.vz / 100.0, seq=self._cur)
            if self._att is not None:
                s.roll, s.pitch, s.yaw = self._att
            if self._hud is not None:
                s.airspeed, s.throttle = self._hud
            if self._nav is not None:
                s.nav_roll, s.xtrack = self._nav
            self.rec.samples.append(s)
        elif t == "NAV_CONTROLLER_OUTPUT":
            self._nav = (m.nav_roll, m.xtrack_error)
        elif t == "ATTITUDE":
            self.last_t = max(self.last_t, m.time_boot_ms / 1000.0)
            self._att = (m.roll, m.pitch, m.yaw)
        elif t == "VFR_HUD":
            self._hud = (m.airspeed, m.throttle)
        elif t == "SYSTEM_TIME":
            self.last_t = max(self.last_t, m.time_boot_ms / 1000.0)
        elif t == "MISSION_ITEM_REACHED":
            self.rec.reached.append((m.seq, self.last_t))
        elif t == "MISSION_CURRENT":
            if m.seq != self._cur:
                self.rec.current.append((self.last_t, m.seq))
            self._cur = m.seq
        elif t == "STATUSTEXT":
            self.rec.texts.append((self.last_t, m.text))
        elif t == "HOME_POSITION":
            self.rec.home = (m.latitude / 1e7, m.longitude / 1e7, m.altitude / 1000.0)

    def recv(self, timeout: float):
        m = self.mav.recv_match(blocking=True, timeout=timeout)
        if m is not None and m.get_type() != "BAD_DATA" and m.get_srcSystem() == self.sysid:
            self._handle(m)
        return m

    def pump(self, seconds: float, until=None):
        """Read messages for `seconds` of wall time, or until `until(msg)` is true."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            m = self.recv(min(0.2, max(end - time.monotonic(), 0.01)))
            if m is not None and until is not None and until(m):
                return m
            self._check_alive()
        return None

    def _check_alive(self):
        if self.proc is not None and self.proc.poll() is not None:
            raise RuntimeError(f"arduplane exited with {self.proc.returncode}")

    def command(self, cmd: int, *p, timeout: float = 5.0) -> int:
        p = list(p) + [0.0] * (7 - len(p))
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.mav.mav.command_long_send(self.sysid, 1, cmd, 0, *p)
            m = self.pump(1.0, lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd)
            if m is not None:
                return m.result
        raise TimeoutError(f"no COMMAND_ACK for {cmd}")

    def set_interval(self, msg_id: int, hz: float):
        self.command(apm.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)

    def set_param(self, name: str, value: float, timeout: float = 5.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.mav.mav.param_set_send(self.sysid, 1, name.encode(), float(value), apm.MAV_PARAM_TYPE_REAL32)
            m = self.pump(1.0, lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name)
            if m is not None:
                return m.param_value
        raise TimeoutError(f"PARAM_SET {name}: no PARAM_VALUE")

    def upload(self, items: list, timeout: float = 30.0):
        """items: MAVLink_mission_item_int_message list (seq 0 = home)."""
        n = len(items)
        end = time.monotonic() + timeout
        self.mav.mav.mission_count_send(self.sysid, 1, n, 0)
        last_progress = time.monotonic()
        while time.monotonic() < end:
            m = self.recv(0.2)
            self._check_alive()
            if m is None:
                if time.monotonic() - last_progress > 2.0:
                    self.mav.mav.mission_count_send(self.sysid, 1, n, 0)
                    last_progress = time.monotonic()
                continue
            t = m.get_type()
            if t in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
                last_progress = time.monotonic()
                self.mav.mav.send(items[m.seq])
            elif t == "MISSION_ACK":
                if m.type != 0:
                    raise RuntimeError(f"mission upload refused: {m}")
                return
        raise TimeoutError("mission upload timed out")

    # -- flight -----------------------------------------------------------------------------
    def wait_ready(self, timeout: float = 120.0):
        """Streams up, GPS 3D fix, home known, and arming accepted."""
        self.pump(2.0)
        for mid, hz in ((33, 25), (30, 25), (74, 10), (62, 10), (42, 5), (2, 5), (24, 2), (242, 0.5)):
            self.set_interval(mid, hz)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.pump(1.0, lambda m: m.get_type() == "GPS_RAW_INT" and m.fix_type >= 3)
            if m is not None:
                break
        else:
            raise TimeoutError("no GPS fix")
        while time.monotonic() < end:
            self.command(apm.MAV_CMD_REQUEST_MESSAGE, 242)
            if self.pump(1.0, lambda m: m.get_type() == "HOME_POSITION") is not None:
                break
        while time.monotonic() < end:
            if self.command(apm.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0:
                return
            self.pump(1.0)
        raise TimeoutError("arming refused")

    def item(self, seq: int, command: int, lat=0.0, lon=0.0, rel_alt=0.0, p1=0.0, p2=0.0, p3=0.0, p4=0.0,
             frame=apm.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
        return apm.MAVLink_mission_item_int_message(self.sysid, 1, seq, frame, command, 0, 1, p1, p2, p3, p4,
                                                     int(round(lat * 1e7)), int(round(lon * 1e7)), rel_alt, 0)

    def start_auto(self):
        r = self.command(apm.MAV_CMD_DO_SET_MODE, apm.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, AUTO_MODE)
        if r != 0:
            raise RuntimeError(f"AUTO refused ({r})")


def stop_all():
    """Kill every instance this process started (each by its own pid) and remove their dirs."""
    with _LIVE_LOCK:
        live = list(LIVE)
    for ap in live:
        ap.kill()
