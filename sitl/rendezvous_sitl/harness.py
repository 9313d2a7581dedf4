"""ArduPlane SITL harness: one real ArduPlane 4.5.6 per [[uav]] of a mission file, airborne
and loitering through the UAV's start position at its course, handed to a GCS under test.

Each aircraft runs in its own temporary directory with its own instance number (`-I`,
ports 5760+10N ...) and `--sysid`; SERIAL1 is a `udpclient` to the GCS port under test
(ArduPlane's default stream rates there are left alone: the GCS must cope with them),
SERIAL0 a TCP server the harness itself connects to and flies the aircraft over.

Placement (why): ArduPlane boots on the ground at `--home` and cannot be started in the
air, so each aircraft takes off and climbs into a clockwise NAV_LOITER_UNLIM circle that
passes through its mission position P at its course. The circle's centre C lies
`LOITER_FLOWN_M` to the right of the course at P (for a clockwise circle the centre is on
the right), at P's height above the origin; home is on the ground directly below C
(height = the origin's `alt_m`, so relative altitudes are heights above the origin, as in
the mission file) with the home heading along the course. Taking off at the centre keeps
the climb-out inside the circle, so no time is spent transiting; the aircraft takes off to
`TAKEOFF_ALT_M` and climbs the rest at TECS's climb limit while circling. ArduPlane flies
a commanded loiter radius wider than commanded (L1 tracks outside a tight circle), so the
circle is commanded at `LOITER_CMD_M` and placed by the radius actually flown,
`LOITER_FLOWN_M` (measured on this binary with plane.parm, no wind: see the README).

Nothing here runs a flight plan: the GCS under test does that over SERIAL1.
"""

from __future__ import annotations

import ctypes
import json
import math
import os
import queue
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field

from . import geo, handover, scenario
from .gcsclient import Gcs, GcsTimeout, item_int
from .mav import mavlink as C

EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_NO_BINARY = 0, 1, 2, 3

AUTO_MODE = 10
INITIALISING_MODE = 16
# Loiter geometry (handover.py; module doc and README): the radius commanded and the radius
# ArduPlane 4.5.6 flies it at with plane.parm at 22 m/s, no wind (measured: 116.6-117.7 m mean).
LOITER_CMD_M = handover.LOITER_CMD_M
LOITER_FLOWN_M = 117.0
# Ready when the aircraft circles within these of its circle and altitude.
ALT_TOL_M = 3.0
RADIUS_TOL_M = 30.0
# Simulated seconds between arming attempts (ArduPlane refuses until its EKF uses GPS).
ARM_RETRY_SIM_S = 2.0
# SERIAL0 (harness link only): position reports every 200 ms of simulated time.
SERIAL0_POSITION_US = 200_000
GRACE_S = 3.0

BUILD_HINT = ("build ArduPlane 4.5.6 SITL (ArduPilot tag Plane-4.5.6) as ArduPilot's documentation says "
              "(https://ardupilot.org/dev/docs/sitl-simulator-software-in-the-loop.html), then set "
              "ARDUPLANE_BIN=/path/to/arduplane (and ARDUPLANE_DEFAULTS=/path/to/plane.parm, ArduPilot's "
              "Tools/autotest/models/plane.parm, unless it lies next to the binary), or put both in "
              "~/.local/share/rendezvous/arduplane/")


class NoBinary(Exception):
    """The ArduPlane SITL binary or its defaults file is missing; the message says how to get it."""


#: The largest ArduPlane SITL instance number (-I is kept in a uint8_t).
MAX_INSTANCE = 255


class UsageError(Exception):
    pass


def repo_root() -> str:
    return os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def user_binary_path(env=None) -> str:
    """The per-user place of the binary: `$XDG_DATA_HOME/rendezvous/arduplane/arduplane`
    (`~/.local/share/...` without XDG_DATA_HOME), outside any checkout."""
    env = os.environ if env is None else env
    data = env.get("XDG_DATA_HOME") or os.path.join(os.path.expanduser("~"), ".local", "share")
    return os.path.join(data, "rendezvous", "arduplane", "arduplane")


def default_binary(env=None) -> str | None:
    """The per-user binary (see `user_binary_path`), if there is one."""
    cand = user_binary_path(env)
    return cand if os.path.exists(cand) else None


def find_binary(bin_arg: str | None = None, defaults_arg: str | None = None, env=None) -> tuple[str, str]:
    """(arduplane binary, plane.parm): `bin_arg`, else env ARDUPLANE_BIN, else the per-user
    binary (`user_binary_path`); the defaults from `defaults_arg`, env ARDUPLANE_DEFAULTS,
    or plane.parm next to the binary."""
    env = os.environ if env is None else env
    path = bin_arg or env.get("ARDUPLANE_BIN")
    if not path:
        path = default_binary(env)
    if not path:
        raise NoBinary(f"no ArduPlane SITL binary: ARDUPLANE_BIN is not set and there is no {user_binary_path(env)}; "
                       + BUILD_HINT)
    if not (os.path.isfile(path) and os.access(path, os.X_OK)):
        raise NoBinary(f"ArduPlane SITL binary {path!r} does not exist or is not executable; " + BUILD_HINT)
    defaults = defaults_arg or env.get("ARDUPLANE_DEFAULTS") or os.path.join(os.path.dirname(path), "plane.parm")
    if not os.path.isfile(defaults):
        raise NoBinary(f"ArduPlane defaults file {defaults!r} not found (set ARDUPLANE_DEFAULTS to ArduPilot's "
                       "Tools/autotest/models/plane.parm)")
    return os.path.abspath(path), os.path.abspath(defaults)


@dataclass
class Placement:
    uav_id: str
    sysid: int
    instance: int
    position: tuple[float, float, float]  # P, ENU from the origin
    heading_deg: float
    centre: tuple[float, float]  # C, ENU
    home: tuple[float, float, float]  # lat, lon, alt AMSL (ground below C)
    centre_geo: tuple[float, float]  # lat, lon of C
    loiter_rel_alt: float  # P's height above home (m)
    takeoff_rel_alt: float
    radius_cmd: float
    radius_flown: float

    def home_arg(self) -> str:
        lat, lon, alt = self.home
        return f"{lat:.8f},{lon:.8f},{alt:.2f},{self.heading_deg % 360.0:.1f}"


def place(origin: geo.Origin, uav, instance: int, radius_cmd: float = LOITER_CMD_M,
          radius_flown: float = LOITER_FLOWN_M) -> Placement:
    """Where to put one aircraft so that its clockwise loiter passes through the UAV's
    position at its course (module doc)."""
    x, y, z = uav.position
    cx, cy = handover.centre((x, y), uav.heading_deg, radius_flown)
    clat, clon, _ = origin.enu_to_geodetic(cx, cy, 0.0)
    ground = origin.alt_m
    _, _, h = origin.enu_to_geodetic(x, y, z)  # P's height (the tangent plane curves away from the ellipsoid)
    rel = h - ground
    if rel < 2 * ALT_TOL_M:
        raise UsageError(f"uav {uav.id}: position z = {z:g} m is too close to the ground (the origin's height)")
    return Placement(uav.id, uav.sysid, instance, (x, y, z), uav.heading_deg, (cx, cy), (clat, clon, ground),
                     (clat, clon), rel, handover.takeoff_alt(rel), radius_cmd, radius_flown)


def takeoff_mission(p: Placement) -> list:
    """Item 0 home, NAV_TAKEOFF, then a clockwise NAV_LOITER_UNLIM about C at P's height."""
    s = p.sysid
    lat, lon, alt = p.home
    return [
        item_int(s, 0, C.MAV_CMD_NAV_WAYPOINT, 0, lat=lat, lon=lon, alt=alt),
        item_int(s, 1, C.MAV_CMD_NAV_TAKEOFF, 6, p=(handover.TAKEOFF_PITCH_DEG, 0, 0, 0), alt=p.takeoff_rel_alt),
        item_int(s, handover.LOITER_SEQ, C.MAV_CMD_NAV_LOITER_UNLIM, 6, p=(0, 0, p.radius_cmd, 0), lat=p.centre_geo[0],
                 lon=p.centre_geo[1], alt=p.loiter_rel_alt),
    ]


def die_with_parent(sig=signal.SIGTERM):
    """PR_SET_PDEATHSIG: get `sig` when the parent (thread) dies."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, sig)
    except OSError:
        pass


class EventLog:
    def __init__(self, path: str | None):
        self.lock = threading.Lock()
        self.f = open(path, "a", encoding="utf-8") if path else None

    def write(self, **ev):
        ev.setdefault("wall_time", round(time.time(), 3))
        line = json.dumps(ev, separators=(",", ":"))
        with self.lock:
            if self.f:
                self.f.write(line + "\n")
                self.f.flush()

    def close(self):
        with self.lock:
            if self.f:
                self.f.close()
                self.f = None


@dataclass
class Aircraft:
    place: Placement
    dir: str
    proc: subprocess.Popen | None = None
    link: Gcs | None = None
    state: str = "starting"
    ready_sim_s: float | None = None
    ready_wall_s: float | None = None
    error: str | None = None
    radius_seen: list = field(default_factory=list)

    @property
    def tcp_port(self) -> int:
        return 5760 + 10 * self.place.instance


class Harness:
    def __init__(self, mission_path: str, gcs: str, *, speedup: float = 10.0, instance_base: int = 0,
                 binary: str | None = None, defaults: str | None = None, params: dict | None = None,
                 wind: tuple[float, float] | None = None, keep_dirs: bool = False, log: str | None = None,
                 uavs: list[str] | None = None, ready_timeout_sim: float = 900.0, out=None, err=None):
        self.binary, self.defaults = find_binary(binary, defaults)
        try:
            self.mission = scenario.load(mission_path)
        except (OSError, KeyError, ValueError) as e:
            raise UsageError(f"{mission_path}: {e}") from e
        scheme, _, rest = gcs.partition(":")
        host, _, port = rest.rpartition(":")
        if scheme not in ("udp", "udpout", "udpclient") or not host or not port.isdigit():
            raise UsageError(f"--gcs {gcs!r}: expected udp:HOST:PORT (ArduPlane's SERIAL1 is a udpclient to it)")
        self.gcs_host, self.gcs_port = host, int(port)
        if speedup <= 0:
            raise UsageError("--speedup must be positive")
        self.speedup = speedup
        self.params = dict(params or {})
        if wind is not None:
            self.params.setdefault("SIM_WIND_SPD", wind[0])
            self.params.setdefault("SIM_WIND_DIR", wind[1])
        self.keep_dirs = keep_dirs
        self.log = EventLog(log)
        self.out = out or sys.stdout
        self.err = err or sys.stderr
        self.ready_timeout_sim = ready_timeout_sim
        chosen = [u for u in self.mission.uavs if not uavs or u.id in uavs]
        if uavs:
            missing = set(uavs) - {u.id for u in chosen}
            if missing:
                raise UsageError(f"no [[uav]] with id {', '.join(sorted(missing))}")
        if not chosen:
            raise UsageError(f"{mission_path}: no [[uav]]")
        # ArduPlane keeps -I in 8 bits: -I 256 would open the ports of -I 0 (another
        # instance's, or a user's SITL).
        last = instance_base + len(chosen) - 1
        if instance_base < 0 or last > MAX_INSTANCE:
            raise UsageError(f"--instance-base {instance_base}: instances {instance_base}..{last} must lie in "
                             f"0..{MAX_INSTANCE} (ArduPlane's -I is 8 bits)")
        self.placements = [place(self.mission.origin, u, instance_base + i) for i, u in enumerate(chosen)]
        self.aircraft: list[Aircraft] = []
        self.stop = threading.Event()
        self.events: queue.Queue = queue.Queue()
        self.t0 = time.monotonic()
        self.root: str | None = None

    # -- output ------------------------------------------------------------------------
    def say(self, text: str):
        print(f"arduplane: {text}", file=self.err, flush=True)

    def event(self, ac: Aircraft | None, name: str, **kw):
        if ac is not None:
            kw.update(uav=ac.place.uav_id, sysid=ac.place.sysid, instance=ac.place.instance)
            if ac.link is not None and ac.place.sysid in ac.link.boot_ms:
                kw.setdefault("sim_time_s", ac.link.boot_ms[ac.place.sysid] / 1000.0)
        self.log.write(event=name, wall_s=round(time.monotonic() - self.t0, 3), **kw)

    # -- processes ---------------------------------------------------------------------
    def spawn_all(self):
        """Start every ArduPlane from this (the main) thread: PR_SET_PDEATHSIG fires when the
        spawning thread exits, so the workers must not spawn."""
        self.root = tempfile.mkdtemp(prefix="rendezvous-arduplane-")
        for p in self.placements:
            d = os.path.join(self.root, f"{p.uav_id}-I{p.instance}")
            os.makedirs(d)
            ac = Aircraft(p, d)
            self.aircraft.append(ac)
            extra = os.path.join(d, "harness.parm")
            with open(extra, "w", encoding="utf-8") as f:
                f.write("# written by sitl/arduplane.py\n")
                for k, v in self.params.items():
                    f.write(f"{k} {v}\n")
            cmd = [self.binary, "--model", "plane", "--speedup", f"{self.speedup:g}", "-I", str(p.instance),
                   "--sysid", str(p.sysid), "-w", "--home", p.home_arg(),
                   "--defaults", f"{self.defaults},{extra}",
                   "--serial0", "tcp:0", "--serial1", f"udpclient:{self.gcs_host}:{self.gcs_port}",
                   "--serial2", "none"]
            out = open(os.path.join(d, "arduplane.log"), "wb")
            ac.proc = subprocess.Popen(cmd, cwd=d, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                       preexec_fn=die_with_parent)
            out.close()
            self.event(ac, "spawn", pid=ac.proc.pid, dir=d, cmd=cmd, home=p.home, centre_enu=p.centre,
                       loiter_rel_alt=p.loiter_rel_alt)
            self.say(f"{p.uav_id} (sysid {p.sysid}) -I {p.instance} pid {ac.proc.pid}, dir {d}")

    def log_tail(self, ac: Aircraft, n: int = 8) -> str:
        try:
            with open(os.path.join(ac.dir, "arduplane.log"), "rb") as f:
                lines = f.read().decode(errors="replace").splitlines()
            return " | ".join(lines[-n:])
        except OSError:
            return "(no log)"

    def cleanup(self):
        self.stop.set()
        for ac in self.aircraft:
            if ac.link is not None:
                ac.link.close()
        for ac in self.aircraft:
            if ac.proc is not None and ac.proc.poll() is None:
                ac.proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + GRACE_S
        for ac in self.aircraft:
            if ac.proc is None:
                continue
            try:
                ac.proc.wait(max(deadline - time.monotonic(), 0.01))
            except subprocess.TimeoutExpired:
                ac.proc.kill()
                ac.proc.wait()
        if self.root and not self.keep_dirs:
            shutil.rmtree(self.root, ignore_errors=True)
        elif self.root:
            self.say(f"kept {self.root}")
        self.event(None, "exit")
        self.log.close()

    # -- one aircraft ------------------------------------------------------------------
    def _sim(self, ac: Aircraft) -> float:
        t = ac.link.boot_ms.get(ac.place.sysid) if ac.link else None
        return (t or 0) / 1000.0

    def _wall(self, sim_s: float) -> float:
        return sim_s / self.speedup

    def _check(self, ac: Aircraft, deadline_wall: float, what: str):
        if self.stop.is_set():
            raise InterruptedError()
        if ac.proc.poll() is not None:
            raise RuntimeError(f"ArduPlane exited with {ac.proc.returncode} while {what}: {self.log_tail(ac)}")
        if time.monotonic() > deadline_wall:
            raise TimeoutError(f"timed out while {what} (sim {self._sim(ac):.1f} s)")

    def _wait(self, ac: Aircraft, pred, deadline_wall: float, what: str):
        while True:
            self._check(ac, deadline_wall, what)
            m = ac.link.next(0.2)
            if m is None or m.get_srcSystem() != ac.place.sysid:
                continue
            self._observe(ac, m)
            if pred(m):
                return m

    def _observe(self, ac: Aircraft, m):
        t = m.get_type()
        if t == "STATUSTEXT":
            text = m.text.decode(errors="replace") if isinstance(m.text, bytes) else m.text
            self.event(ac, "statustext", severity=m.severity, text=text.rstrip("\x00"))

    def bring_up(self, ac: Aircraft):
        p = ac.place
        s = p.sysid
        deadline = self.t0 + self._wall(self.ready_timeout_sim) + 30.0
        try:
            ac.state = "connecting"
            end = time.monotonic() + 30.0
            while True:
                self._check(ac, deadline, f"connecting to SERIAL0 tcp:127.0.0.1:{ac.tcp_port}")
                try:
                    ac.link = Gcs.tcp_connect("127.0.0.1", ac.tcp_port, timeout=1.0)
                    break
                except OSError:
                    if time.monotonic() > end:
                        raise RuntimeError(f"cannot connect to SERIAL0 on tcp port {ac.tcp_port}: {self.log_tail(ac)}")
            ac.state = "waiting for its heartbeat"
            # Until its heartbeat leaves INITIALISING (mode 16) ArduPlane refuses missions (NO_SPACE).
            self._wait(ac, lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1
                       and m.custom_mode != INITIALISING_MODE, deadline, ac.state)
            self.event(ac, "heartbeat")
            ack = ac.link.command_long(s, C.MAV_CMD_SET_MESSAGE_INTERVAL, [33, SERIAL0_POSITION_US])
            if ack is None or ack.result != C.MAV_RESULT_ACCEPTED:
                raise RuntimeError(f"SET_MESSAGE_INTERVAL on SERIAL0 not accepted: {ack}")
            ac.state = "uploading the take-off mission"
            ack = ac.link.upload(s, takeoff_mission(p), timeout=10.0)
            if ack is None or ack.type != C.MAV_MISSION_ACCEPTED:
                raise RuntimeError(f"take-off mission upload failed: {ack}")
            self.event(ac, "mission_uploaded")
            ac.state = "waiting for a GPS fix and home"
            self._wait(ac, lambda m: m.get_type() == "GLOBAL_POSITION_INT" and m.lat != 0, deadline, ac.state)
            self.event(ac, "position")
            ac.state = "arming"
            while True:
                self._check(ac, deadline, ac.state)
                ack = ac.link.arm(s, True, timeout=1.0)
                if ack is not None and ack.result == C.MAV_RESULT_ACCEPTED:
                    break
                t_next = self._sim(ac) + ARM_RETRY_SIM_S
                self._wait(ac, lambda m: self._sim(ac) >= t_next, deadline, ac.state)
            self.event(ac, "armed")
            ac.state = "switching to AUTO"
            ack = ac.link.set_mode(s, AUTO_MODE)
            if ack is None or ack.result != C.MAV_RESULT_ACCEPTED:
                raise RuntimeError(f"DO_SET_MODE AUTO not accepted: {ack}")
            self.event(ac, "auto")
            ac.state = "taking off"
            self._wait(ac, lambda m: m.get_type() == "MISSION_CURRENT" and m.seq == handover.LOITER_SEQ, deadline,
                       ac.state)
            self.event(ac, "takeoff_complete")
            ac.state = "climbing into the loiter"
            cx, cy = p.centre
            good = 0
            while good < 3:
                m = self._wait(ac, lambda m: m.get_type() == "GLOBAL_POSITION_INT", deadline, ac.state)
                e, n, _ = self.mission.origin.geodetic_to_enu(m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0)
                r = math.hypot(e - cx, n - cy)
                dz = m.relative_alt / 1000.0 - p.loiter_rel_alt
                good = good + 1 if (abs(dz) <= ALT_TOL_M and abs(r - p.radius_flown) <= RADIUS_TOL_M) else 0
            ac.state = "ready"
            ac.ready_sim_s = self._sim(ac)
            ac.ready_wall_s = time.monotonic() - self.t0
            self.event(ac, "ready", radius_m=round(r, 1), alt_error_m=round(dz, 2))
            self.events.put(("ready", ac, None))
        except InterruptedError:
            return
        except (RuntimeError, TimeoutError, GcsTimeout, OSError, ConnectionError) as e:
            ac.state = "failed"
            ac.error = f"{p.uav_id} (sysid {p.sysid}, -I {p.instance}): {e}"
            self.event(ac, "failed", error=str(e))
            self.events.put(("failed", ac, ac.error))
            return
        self.monitor(ac)

    def monitor(self, ac: Aircraft):
        """Keep reading SERIAL0 after ready (the log gets status texts and radius figures)."""
        cx, cy = ac.place.centre
        last_mode = None
        while not self.stop.is_set():
            try:
                m = ac.link.next(0.2)
            except (OSError, ConnectionError):
                return
            if m is None or m.get_srcSystem() != ac.place.sysid:
                continue
            self._observe(ac, m)
            t = m.get_type()
            if t == "HEARTBEAT" and m.get_srcComponent() == 1 and m.custom_mode != last_mode:
                last_mode = m.custom_mode
                self.event(ac, "mode", custom_mode=m.custom_mode, base_mode=m.base_mode)
            elif t == "GLOBAL_POSITION_INT" and ac.state == "ready" and len(ac.radius_seen) < 2000:
                e, n, _ = self.mission.origin.geodetic_to_enu(m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0)
                ac.radius_seen.append(math.hypot(e - cx, n - cy))

    # -- the whole run -----------------------------------------------------------------
    def run(self, stop_requested) -> int:
        """Bring every aircraft up, print the ready lines, keep them flying until
        `stop_requested()`; returns the exit code. Cleanup is the caller's (cleanup())."""
        self.spawn_all()
        for ac in self.aircraft:
            threading.Thread(target=self.bring_up, args=(ac,), daemon=True, name=f"ap-{ac.place.uav_id}").start()
        ready = 0
        announced = False
        while not stop_requested():
            for ac in self.aircraft:
                if ac.proc.poll() is not None and ac.state != "failed":
                    msg = (f"{ac.place.uav_id} (sysid {ac.place.sysid}): ArduPlane exited with {ac.proc.returncode}: "
                           f"{self.log_tail(ac)}")
                    self.say(msg)
                    self.event(ac, "died", code=ac.proc.returncode)
                    return EXIT_FAILED
            try:
                kind, ac, msg = self.events.get(timeout=0.1)
            except queue.Empty:
                continue
            if kind == "failed":
                self.say(msg)
                return EXIT_FAILED
            ready += 1
            p = ac.place
            print(f"airborne {p.uav_id} sysid={p.sysid} instance={p.instance} pid={ac.proc.pid} "
                  f"sim_s={ac.ready_sim_s:.1f} wall_s={ac.ready_wall_s:.1f} "
                  f"centre_enu={p.centre[0]:.1f},{p.centre[1]:.1f} radius_m={p.radius_flown:g} "
                  f"alt_m={p.position[2]:g}", file=self.out, flush=True)
            if ready == len(self.aircraft) and not announced:
                announced = True
                wall = time.monotonic() - self.t0
                sims = ", ".join(f"{a.place.uav_id} {a.ready_sim_s:.1f} s" for a in self.aircraft)
                self.say(f"all {ready} airborne and loitering after {wall:.1f} s wall (sim: {sims})")
                self.event(None, "all_ready", total_wall_s=round(wall, 3),
                           sim_s={a.place.uav_id: a.ready_sim_s for a in self.aircraft})
                print("ready", file=self.out, flush=True)
        for ac in self.aircraft:
            if ac.radius_seen:
                rs = ac.radius_seen
                self.event(ac, "loiter_radius", mean_m=round(sum(rs) / len(rs), 2), min_m=round(min(rs), 2),
                           max_m=round(max(rs), 2), samples=len(rs))
        return EXIT_OK
