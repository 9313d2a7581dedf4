"""sitl/arduplane.py: real ArduPlane SITL instances airborne for a GCS, and nothing left behind.

The tests with real aircraft need the binary (ARDUPLANE_BIN, or ~/.local/share/rendezvous/arduplane/
outside the repository) and are skipped with the reason otherwise. They use ArduPlane instances
ARDUPLANE_INSTANCE_BASE .. +2 (default 0..2) and take ~10 s each at speedup 10.
"""

import json
import math
import os
import select
import signal
import subprocess
import sys
import time

import pytest

from rendezvous_sitl import harness, scenario
from rendezvous_sitl.gcsclient import Gcs

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(HERE, "arduplane.py")
DATA = os.path.join(HERE, "tests", "data")
THREE = os.path.join(DATA, "three_uavs.toml")
BASE = int(os.environ.get("ARDUPLANE_INSTANCE_BASE", "0"))


def binary_or_skip():
    try:
        return harness.find_binary()
    except harness.NoBinary as e:
        pytest.skip(f"ArduPlane SITL not available: {e}")


# -- no binary needed ---------------------------------------------------------------------
def test_placement_puts_the_circle_through_the_position_at_the_course():
    mf = scenario.load(THREE)
    for i, u in enumerate(mf.uavs):
        p = harness.place(mf.origin, u, BASE + i)
        x, y, z = u.position
        cx, cy = p.centre
        assert math.hypot(cx - x, cy - y) == pytest.approx(harness.LOITER_FLOWN_M)
        # clockwise circle: at P the velocity (sin psi, cos psi) is the tangent, so the
        # centre lies on the right of the course
        psi = math.radians(u.heading_deg)
        vx, vy = math.sin(psi), math.cos(psi)
        rx, ry = x - cx, y - cy
        assert rx * vx + ry * vy == pytest.approx(0.0, abs=1e-9)  # tangent at P
        assert rx * vy - ry * vx < 0  # clockwise: (P - C) x v points down
        # home on the ground below the centre, heading along the course
        e, n, u_ = mf.origin.geodetic_to_enu(*p.home)
        assert (e, n) == pytest.approx((cx, cy), abs=1e-3) and p.home[2] == mf.origin.alt_m
        assert p.home_arg().endswith(f",{u.heading_deg % 360:.1f}")
        assert p.loiter_rel_alt == pytest.approx(z, abs=1.0)  # tangent plane vs ellipsoid: < 1 m here
        items = harness.takeoff_mission(p)
        assert [it.command for it in items] == [16, 22, 17] and items[2].param3 == harness.LOITER_CMD_M


def test_missing_binary_exits_3_and_says_how_to_get_one(tmp_path):
    env = dict(os.environ, ARDUPLANE_BIN=str(tmp_path / "nope"))
    r = subprocess.run([sys.executable, SCRIPT, THREE, "--gcs", "udp:127.0.0.1:9"], env=env,
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == harness.EXIT_NO_BINARY
    assert "ARDUPLANE_BIN" in r.stderr and "Plane-4.5.6" in r.stderr and "ardupilot.org/dev/docs" in r.stderr
    assert "waf" not in r.stderr, "no build recipe: ArduPilot's documentation says how"
    assert r.stdout == ""


def test_bad_input_exits_2(tmp_path):
    exe, _ = binary_or_skip()
    for args in (["--gcs", "tcp:127.0.0.1:5"], ["--gcs", "udp:127.0.0.1:9", "--param", "X"],
                 ["--gcs", "udp:127.0.0.1:9", "--uav", "nobody"],
                 ["--gcs", "udp:127.0.0.1:9", "--instance-base", "254"],
                 ["--gcs", "udp:127.0.0.1:9", "--instance-base", "-1"]):
        r = subprocess.run([sys.executable, SCRIPT, THREE, *args], capture_output=True, text=True, timeout=30)
        assert r.returncode == harness.EXIT_USAGE, (args, r.stderr)
        if "--instance-base" in args:
            assert "0..255" in r.stderr, r.stderr
    r = subprocess.run([sys.executable, SCRIPT, str(tmp_path / "missing.toml"), "--gcs", "udp:127.0.0.1:9"],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == harness.EXIT_USAGE and "missing.toml" in r.stderr


# -- with real ArduPlane ------------------------------------------------------------------
class Run:
    """The harness as a child process, a GCS socket it sends to, and its event log."""

    def __init__(self, tmp_path, uavs=None, via_parent=False):
        self.gcs = Gcs.udp_listen()
        self.log = tmp_path / "harness.jsonl"
        cmd = [sys.executable, SCRIPT, THREE, "--gcs", f"udp:127.0.0.1:{self.gcs.port}", "--speedup", "10",
               "--instance-base", str(BASE), "--log", str(self.log)]
        for u in uavs or []:
            cmd += ["--uav", u]
        if via_parent:
            # a parent that starts the harness and then can be killed without a chance to clean up
            wrapper = ("import subprocess, sys, time; p = subprocess.Popen(sys.argv[1:]); "
                       "print(p.pid, flush=True); time.sleep(3600)")
            self.parent = subprocess.Popen([sys.executable, "-c", wrapper, *cmd], stdout=subprocess.PIPE, text=True)
            self.pid = int(self.parent.stdout.readline())
            self.proc = None
        else:
            self.parent = None
            self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            self.pid = self.proc.pid
        os.set_blocking((self.proc.stdout if self.proc else self.parent.stdout).fileno(), False)
        self.lines = []

    def spawned(self):
        evs = [json.loads(line) for line in self.log.read_text().splitlines()] if self.log.exists() else []
        return [e for e in evs if e["event"] == "spawn"]

    def read_lines(self):
        f = self.proc.stdout if self.proc else None
        if f is None:
            return
        while True:
            line = f.readline()
            if not line:
                return
            self.lines.append(line.strip())

    def wait_ready(self, timeout=120.0):
        """Listen on the GCS port until the harness prints `ready`; returns every message seen."""
        seen = []
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.gcs.next(0.2)
            if m is not None:
                seen.append(m)
            self.read_lines()
            if "ready" in self.lines:
                return seen
            if self.proc is not None and self.proc.poll() is not None:
                raise AssertionError(f"harness exited {self.proc.returncode}: {self.proc.stderr.read()}")
        raise AssertionError(f"not ready after {timeout} s: {self.lines}")

    def close(self):
        for p in (self.proc, self.parent):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
        if self.parent is not None:
            try:
                os.kill(self.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self.gcs.close()


def alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


def wait_gone(pid, timeout):
    """Wait for a process that is not our child to exit (pidfd: readable once it is gone)."""
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        return True
    try:
        r, _, _ = select.select([fd], [], [], timeout)
        return bool(r) or not alive(pid)
    finally:
        os.close(fd)


def assert_nothing_left(spawned, timeout=10.0):
    end = time.monotonic() + timeout
    for s in spawned:
        wait_gone(s["pid"], max(end - time.monotonic(), 0.0))
    assert not [s["pid"] for s in spawned if alive(s["pid"])], "ArduPlane processes left running"
    assert not [s["dir"] for s in spawned if os.path.exists(s["dir"])], "temp dirs left behind"
    roots = {os.path.dirname(s["dir"]) for s in spawned}
    assert not [r for r in roots if os.path.exists(r)]


def test_three_aircraft_airborne_on_one_port_then_sigterm_cleans_up(tmp_path):
    binary_or_skip()
    run = Run(tmp_path)
    try:
        seen = run.wait_ready()
        mf = scenario.load(THREE)
        airborne = [line for line in run.lines if line.startswith("airborne ")]
        assert sorted(line.split()[1] for line in airborne) == sorted(u.id for u in mf.uavs)
        assert run.lines[-1] == "ready"
        # on the GCS port: each aircraft from its own source port, armed, AUTO, flying
        seen += run.gcs.collect(1.5)
        sysids = {u.sysid for u in mf.uavs}
        sources = {}
        for m in seen:
            if m.get_srcSystem() in sysids and m.get_srcComponent() == 1:
                sources.setdefault(m.get_srcSystem(), set()).add(m._addr)
        assert set(sources) == sysids
        assert all(len(a) == 1 for a in sources.values()) and len({next(iter(a)) for a in sources.values()}) == 3
        for u in mf.uavs:
            hb = [m for m in seen if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == u.sysid][-1]
            assert hb.custom_mode == 10 and hb.base_mode & 128 and hb.system_status == 4  # AUTO, armed, ACTIVE
            pos = [m for m in seen if m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() == u.sysid][-1]
            assert abs(pos.relative_alt / 1000.0 - u.position[2]) < 2 * harness.ALT_TOL_M
            # the harness asked for 5 Hz positions on SERIAL0 only: the GCS link keeps ArduPlane's 1 Hz
            ts = [m.time_boot_ms for m in seen if m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() == u.sysid]
            dts = sorted(b - a for a, b in zip(ts, ts[1:]))
            assert len(dts) >= 5 and 900 <= dts[len(dts) // 2] <= 1100, dts
            p = harness.place(mf.origin, u, 0)
            e, n, _ = mf.origin.geodetic_to_enu(pos.lat / 1e7, pos.lon / 1e7, pos.alt / 1000.0)
            assert abs(math.hypot(e - p.centre[0], n - p.centre[1]) - harness.LOITER_FLOWN_M) < harness.RADIUS_TOL_M
        spawned = run.spawned()
        assert len(spawned) == 3 and all(alive(s["pid"]) for s in spawned)
        run.proc.send_signal(signal.SIGTERM)
        assert run.proc.wait(timeout=30) == harness.EXIT_OK
        assert_nothing_left(spawned)
    finally:
        run.close()


def test_sigint_before_ready_cleans_up(tmp_path):
    binary_or_skip()
    run = Run(tmp_path, uavs=["alpha", "bravo"])
    try:
        end = time.monotonic() + 30
        while time.monotonic() < end and not any(m.get_type() == "HEARTBEAT" for m in run.gcs.collect(0.2)):
            pass
        spawned = run.spawned()
        assert len(spawned) == 2 and all(alive(s["pid"]) for s in spawned)
        run.proc.send_signal(signal.SIGINT)
        assert run.proc.wait(timeout=30) == harness.EXIT_OK
        run.read_lines()
        assert "ready" not in run.lines
        assert_nothing_left(spawned)
    finally:
        run.close()


def test_parent_death_cleans_up(tmp_path):
    binary_or_skip()
    run = Run(tmp_path, uavs=["alpha", "bravo"], via_parent=True)
    try:
        end = time.monotonic() + 60
        while time.monotonic() < end:
            ms = run.gcs.collect(0.2)
            if any(m.get_type() == "HEARTBEAT" and m.custom_mode == 10 for m in ms):
                break  # flying AUTO
        spawned = run.spawned()
        assert len(spawned) == 2
        run.parent.kill()  # SIGKILL: the parent cannot pass anything on
        run.parent.wait()
        assert wait_gone(run.pid, 30), "the harness outlived its parent"
        assert_nothing_left(spawned)
    finally:
        run.close()
