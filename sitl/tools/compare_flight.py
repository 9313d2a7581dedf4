#!/usr/bin/env python3
"""Fly the same waypoint missions with ArduPlane SITL and with the stub's "ap" guidance, and
compare tracks and timings.

    compare_flight.py record [--cases PATTERN] [--wind-only|--calm-only] [--jobs 3] [--out FILE]
        fly every case with the ArduPlane binary (ARDUPLANE_BIN or ~/.local/share/rendezvous/arduplane), in
        parallel on instances -I 10.. (speedup 10), and write the recorded results (the
        golden data of sitl/tests/test_apguide.py, default sitl/tests/data/ap_golden.json)
    compare_flight.py compare [--golden FILE] [--cases PATTERN] [--json OUT]
        fly the stub in-process from each recorded start state and print a table: stub vs
        ArduPlane per case (time at each waypoint, flown length, cross-track error)

How a case is flown. ArduPlane boots at home (heading east), takes off to 100 m, flies a
straight lead-in east to the first test waypoint L1 = (2300, 0) m (ENU from home) and
then the test waypoints, ending in a NAV_LOITER_UNLIM. The comparison starts when
ArduPlane passes x = 1700 m on the lead-in (steady, level, on the line): the stub starts
there with ArduPlane's interpolated position, air heading, airspeed and height, flies
L1 (set current, AUTO) and the same items after it, with the same parameters and wind.
Times are seconds from that moment. A waypoint's time is when the track crosses the line
through it along the bisector of its corner (continuous, independent of the 10 Hz
navigation tick); "reached" is when MISSION_ITEM_REACHED came (quantised to that tick).
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import math
import os
import signal
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))

from rendezvous_sitl import geo  # noqa: E402
from rendezvous_sitl.mav import Codec, mavlink as C  # noqa: E402

GOLDEN = os.path.join(os.path.dirname(HERE), "tests", "data", "ap_golden.json")
L1_X = 2300.0  # first test waypoint, m east of home
START_X = 1700.0  # where the comparison starts on the lead-in
ALT = 100.0  # m above home
WIND = (5.0, 0.0)  # speed m/s, direction it blows FROM (deg) -- ArduPilot's SIM_WIND_SPD / SIM_WIND_DIR
STEP = 0.02


# -- the cases --------------------------------------------------------------------------------
# A case: test waypoints in ENU metres from home (x, y, z above home, param2), after L1,
# plus parameters for both autopilots.

def _straight():
    return [(L1_X + 2000.0, 0.0, ALT, 2.0)]


def _corner(theta_deg):
    th = math.radians(theta_deg)
    c = (L1_X + 1000.0, 0.0)
    end = (c[0] + 1000.0 * math.cos(th), c[1] + 1000.0 * math.sin(th))
    return [(c[0], c[1], ALT, 2.0), (end[0], end[1], ALT, 2.0)]


def _circle(radius, chord, accept=0.0, turns=1.0):
    """Left-hand circle from L1 + 200 m, tangent to the lead-in, discretised with `chord`,
    then 600 m straight on east."""
    x0 = L1_X + 200.0
    dth = 2.0 * math.asin(min(chord / (2.0 * radius), 1.0))
    n = max(int(round(2 * math.pi * turns / dth)), 3)
    dth = 2 * math.pi * turns / n
    wps = [(x0, 0.0, ALT, accept)]
    for k in range(1, n + 1):
        a = k * dth
        wps.append((x0 + radius * math.sin(a), radius - radius * math.cos(a), ALT, accept))
    wps.append((x0 + 600.0, 0.0, ALT, 2.0))
    return wps


def _climb(gradient, rise=100.0):
    """Level 300 m, climb `rise` at `gradient`, level 500 m, descend it, level 500 m."""
    run = rise / gradient
    x = L1_X + 300.0
    wps = [(x, 0.0, ALT, 2.0)]
    x += run
    wps.append((x, 0.0, ALT + rise, 2.0))
    x += 500.0
    wps.append((x, 0.0, ALT + rise, 2.0))
    x += run
    wps.append((x, 0.0, ALT, 2.0))
    x += 500.0
    wps.append((x, 0.0, ALT, 2.0))
    return wps


def _composite():
    """A ~7.5 km rendezvous-like path: straights, discretised arcs, corners, climb, descent."""
    wps = []
    x, y, z = L1_X, 0.0, ALT

    def go(dx, dy, dz=0.0, acc=2.0):
        nonlocal x, y, z
        x, y, z = x + dx, y + dy, z + dz
        wps.append((x, y, z, acc))

    def arc(radius, deg, left, chord=20.0, acc=0.0):
        nonlocal x, y
        hd = math.atan2(wps[-1][1] - wps[-2][1], wps[-1][0] - wps[-2][0]) if len(wps) > 1 else 0.0
        sgn = 1.0 if left else -1.0
        cx, cy = x - sgn * radius * math.sin(hd), y + sgn * radius * math.cos(hd)
        n = max(int(round(math.radians(deg) * radius / chord)), 2)
        a0 = math.atan2(y - cy, x - cx)
        for k in range(1, n + 1):
            a = a0 + sgn * math.radians(deg) * k / n
            x, y = cx + radius * math.cos(a), cy + radius * math.sin(a)
            wps.append((x, y, z, acc))

    go(800.0, 0.0)
    arc(200.0, 90.0, True)
    go(0.0, 600.0)
    go(0.0, 1000.0, 60.0)  # 6 % climb
    arc(150.0, 120.0, False)
    hd = math.atan2(wps[-1][1] - wps[-2][1], wps[-1][0] - wps[-2][0])
    go(900.0 * math.cos(hd), 900.0 * math.sin(hd))
    go(700.0 * math.cos(hd + math.radians(60)), 700.0 * math.sin(hd + math.radians(60)), -50.0)  # 60 deg corner
    hd = math.atan2(wps[-1][1] - wps[-2][1], wps[-1][0] - wps[-2][0])
    arc(250.0, 75.0, True, chord=30.0)
    hd = math.atan2(wps[-1][1] - wps[-2][1], wps[-1][0] - wps[-2][0])
    go(1000.0 * math.cos(hd), 1000.0 * math.sin(hd), -10.0)
    arc(200.0, 90.0, False)
    hd = math.atan2(wps[-1][1] - wps[-2][1], wps[-1][0] - wps[-2][0])
    go(700.0 * math.cos(hd), 700.0 * math.sin(hd))
    return wps


def _speed(v_to, v_back=None):
    """Straight 4 km with DO_CHANGE_SPEED to v_to after 300 m (and back after 2.3 km)."""
    x = L1_X + 300.0
    wps = [(x, 0.0, ALT, 2.0), dict(cmd=178, p1=0.0, p2=v_to, p3=-1.0)]
    if v_back is not None:
        wps += [(x + 2000.0, 0.0, ALT, 2.0), dict(cmd=178, p1=0.0, p2=v_back, p3=-1.0)]
    wps.append((L1_X + 4000.0, 0.0, ALT, 2.0))
    return wps


def _loiter(turns, radius):
    """NAV_LOITER_TURNS of `radius` 1 km ahead (counter-clockwise), then 1.5 km east."""
    x = L1_X + 1000.0
    return [(x - 400.0, 0.0, ALT, 2.0), dict(cmd=18, x=x, y=0.0, z=ALT, p1=turns, p3=-radius),
            (x + 1500.0, 0.0, ALT, 2.0), (x + 2100.0, 0.0, ALT, 2.0)]


def cases() -> dict:
    out = {"straight": dict(wps=_straight())}
    for th in (30, 60, 90, 135):
        out[f"corner{th}"] = dict(wps=_corner(th))
    for r, chords in ((60, (10, 20)), (100, (10, 20, 40)), (150, (20, 40)), (250, (20, 40))):
        for c in chords:
            out[f"circle{r}c{c}"] = dict(wps=_circle(r, c))
    out["circle40c10"] = dict(wps=_circle(40, 10))
    out["circle150c20a2"] = dict(wps=_circle(150, 20, accept=2.0))
    out["circle100c20p10"] = dict(wps=_circle(100, 20), params={"NAVL1_PERIOD": 10})
    out["circle100c20d085"] = dict(wps=_circle(100, 20), params={"NAVL1_DAMPING": 0.85})
    out["circle150c20v16"] = dict(wps=_circle(150, 20), params={"AIRSPEED_CRUISE": 16})
    out["circle150c20v28"] = dict(wps=_circle(150, 20), params={"AIRSPEED_CRUISE": 28})
    for g in (5, 10, 20, 30):
        for v in (20, 25):
            out[f"climb{g}v{v}"] = dict(wps=_climb(g / 100.0), params={"AIRSPEED_CRUISE": v})
    out["speed22to28to16"] = dict(wps=_speed(28.0, 16.0))
    out["loiter2x150"] = dict(wps=_loiter(2, 150.0))
    out["composite"] = dict(wps=_composite())
    return out


def is_wp(w) -> bool:
    return not isinstance(w, dict)


def case_items(origin, wps):
    """Mission items [command, frame, lat, lon, alt above home, p1, p2, p3] (seq = index):
    home, takeoff, L1, the test items, a loiter 400 m beyond the last waypoint. `origin`
    is ArduPilot SITL's flat world (geo.ArduPilotOrigin), so ArduPlane flies the case's metres."""
    def at(x, y):
        lat, lon, _ = origin.enu_to_geodetic(x, y, 0.0)
        return lat, lon
    items = [[16, 0, origin.lat, origin.lon, 0.0, 0.0, 0.0, 0.0], [22, 6, 0.0, 0.0, ALT, 15.0, 0.0, 0.0],
             [16, 6, *at(L1_X, 0.0), ALT, 0.0, 0.0, 0.0]]
    for w in wps:
        if is_wp(w):
            x, y, z, acc = w
            items.append([16, 6, *at(x, y), z, 0.0, acc, 0.0])
        elif "x" in w:
            items.append([w["cmd"], 6, *at(w["x"], w["y"]), w["z"], w.get("p1", 0.0), 0.0, w.get("p3", 0.0)])
        else:
            items.append([w["cmd"], 2, 0.0, 0.0, 0.0, w.get("p1", 0.0), w.get("p2", 0.0), w.get("p3", 0.0)])
    pts = [w for w in wps if is_wp(w)]
    x, y, z, _ = pts[-1]
    px, py = pts[-2][:2] if len(pts) > 1 else (L1_X, 0.0)
    d = math.hypot(x - px, y - py)
    items.append([17, 6, *at(x + (x - px) / d * 400.0, y + (y - py) / d * 400.0), z, 0.0, 0.0, 0.0])
    return items


def item_points(items, home):
    """(x, y) in SITL's metres of the comparison start, L1 and every later NAV_WAYPOINT."""
    o = geo.ArduPilotOrigin(*home)
    return [(START_X, 0.0)] + [o.geodetic_to_enu(it[2], it[3], 0.0)[:2] for it in items[2:] if it[0] == 16]


# -- flying ArduPlane -----------------------------------------------------------------------------
def fly_arduplane(name, case, wind, instance, speedup=10.0):
    from ap_sitl import ArduPlane, apm

    params = dict(case.get("params", {}))
    if wind:
        params.update({"SIM_WIND_SPD": WIND[0], "SIM_WIND_DIR": WIND[1]})
    n_items = len(case["wps"]) + 4
    t_wall = time.monotonic()
    with ArduPlane(instance, sysid=1, speedup=speedup, params=params) as ap:
        ap.wait_ready()
        home = ap.rec.home
        origin = geo.ArduPilotOrigin(*home)

        items = case_items(origin, case["wps"])
        ap.upload([ap.item(i, cmd, lat, lon, alt, p1=p1, p2=p2, p3=p3, frame=fr)
                   for i, (cmd, fr, lat, lon, alt, p1, p2, p3) in enumerate(items)])
        ap.start_auto()
        last = n_items - 1
        limit = time.monotonic() + 1200.0 / speedup + 120
        while time.monotonic() < limit:
            ap.pump(1.0)
            if any(s == last - 1 for s, _ in ap.rec.reached):
                ap.pump(20.0 / speedup)
                break
        else:
            raise TimeoutError(f"{name}: ArduPlane did not finish the mission")
        rec = ap.rec
    return dict(home=home, items=items, samples=[[s.t, s.lat, s.lon, s.alt, s.vn, s.ve, s.vd, s.airspeed, s.roll,
                                                  s.pitch, s.throttle, s.seq, s.nav_roll, s.xtrack] for s in rec.samples],
                reached=rec.reached, texts=rec.texts, wall_s=time.monotonic() - t_wall)


def ap_track(raw):
    """ENU track (t, x, y, z, vx, vy, vz, eas, roll) of an ArduPlane recording, and its origin
    (metres as SITL's world has them: geo.ArduPilotOrigin)."""
    origin = geo.ArduPilotOrigin(*raw["home"])
    out = []
    for t, lat, lon, alt, vn, ve, vd, eas, roll, pitch, thr, seq, *_ in raw["samples"]:
        if abs(lat) < 1e-6 and abs(lon) < 1e-6:
            continue
        x, y, z = origin.geodetic_to_enu(lat, lon, alt)
        out.append((t, x, y, z, ve, vn, -vd, eas, roll))
    return origin, out


def start_state(track, wind):
    """ArduPlane's interpolated state where it passes x = START_X on the lead-in."""
    for a, b in zip(track, track[1:]):
        if a[1] < START_X <= b[1] and abs(a[2]) < 50:
            f = (START_X - a[1]) / (b[1] - a[1])
            s = [a[i] + f * (b[i] - a[i]) for i in range(len(a))]
            we, wn = wind_vector(wind)
            ax, ay = s[4] - we, s[5] - wn
            return dict(t=s[0], x=s[1], y=s[2], z=s[3], heading_deg=math.degrees(math.atan2(ax, ay)) % 360.0,
                        eas=s[7], gs=math.hypot(s[4], s[5]))
    raise ValueError("the track never passes the start of the comparison")


def wind_vector(wind):
    if not wind:
        return 0.0, 0.0
    spd, frm = WIND
    return -spd * math.sin(math.radians(frm)), -spd * math.cos(math.radians(frm))


# -- flying the stub ---------------------------------------------------------------------------------
class InProcessGcs:
    """Talks to a stub Vehicle in-process through real MAVLink 2 frames."""

    def __init__(self, veh):
        self.veh = veh
        self.gcs, self.air = Codec(255, 190), Codec(veh.cfg.sysid, 1)

    def send(self, msg):
        for m in self.air.decode(self.gcs.encode(msg)):
            self.veh.handle(m, 0)

    def recv(self):
        return [m for msg in self.veh.drain() for m in self.gcs.decode(self.air.encode(msg))]

    def command(self, cmd, *p):
        p = list(p) + [0.0] * (7 - len(p))
        self.send(C.MAVLink_command_long_message(self.veh.cfg.sysid, 1, cmd, 0, *p))
        acks = [m for m in self.recv() if m.get_type() == "COMMAND_ACK" and m.command == cmd]
        if not acks:
            raise RuntimeError(f"no COMMAND_ACK for {cmd}")
        return acks[-1].result

    def upload(self, items):
        self.send(C.MAVLink_mission_count_message(self.veh.cfg.sysid, 1, len(items), 0))
        for _ in range(10 * len(items) + 10):
            msgs = self.recv()
            if any(m.get_type() == "MISSION_ACK" for m in msgs):
                return
            for m in msgs:
                if m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
                    self.send(items[m.seq])
        raise RuntimeError("in-process upload did not finish")


def stub_item(seq, cmd, frame, lat, lon, alt, p1=0.0, p2=0.0, p3=0.0):
    return C.MAVLink_mission_item_int_message(1, 1, seq, frame, cmd, 0, 1, p1, p2, p3, 0.0, int(round(lat * 1e7)),
                                              int(round(lon * 1e7)), alt, 0)


def fly_stub(case, items, wind, start, home, duration=None, gust=None):
    """The stub's Vehicle in-process from `start` with mission `items` (case_items' form);
    returns its track and reached events."""
    from rendezvous_sitl.apmodel import ApParams
    from rendezvous_sitl.vehicle import AUTO, Config, Vehicle

    origin = geo.ArduPilotOrigin(*home)
    ap = ApParams()
    for k, v in case.get("params", {}).items():
        ap.set(k, v)
    we, wn = wind_vector(wind)
    cfg = Config(sysid=1, origin=origin, start=(start["x"], start["y"], start["z"]), heading_deg=start["heading_deg"],
                 airspeed=start["eas"], gps_delay_s=0.0, guidance="ap", ap=ap, wind_e=we, wind_n=wn)
    if gust:
        cfg.gust_std, cfg.gust_tau, cfg.wind_seed = gust
    veh = Vehicle(cfg)
    veh._after_step()  # gps_delay 0: the fix (and home) at t = 0, without moving
    gcs = InProcessGcs(veh)
    gcs.recv()
    gcs.upload([stub_item(i, *it) for i, it in enumerate(items)])
    for cmd, *p in ((400, 1), (224, 2), (176, 1, AUTO)):
        if gcs.command(cmd, *p) != 0:
            raise RuntimeError(f"stub refused command {cmd}")
    last = len(items) - 2
    track, reached, texts = [], [], []
    t_end = duration if duration is not None else math.inf
    after = None
    while veh.sim_t < min(t_end, 2000.0):
        veh.step(STEP)
        s = veh.ac.state
        ve, vn, vu = veh.ac.ground_velocity()
        track.append((veh.sim_t, s.x, s.y, s.z, ve, vn, vu, veh.ac.eas(), s.bank))
        for m in veh.drain():
            t = m.get_type()
            if t == "MISSION_ITEM_REACHED":
                reached.append((m.seq, veh.sim_t))
                if m.seq == last and after is None:
                    after = veh.sim_t + 20.0
            elif t == "STATUSTEXT":
                texts.append((veh.sim_t, m.text))
        veh.events.clear()
        if after is not None and veh.sim_t >= after and duration is None:
            break
    return dict(track=track, reached=reached, texts=texts)


# -- metrics -----------------------------------------------------------------------------------------
def crossing_times(track, pts):
    """For each interior point pts[i] (i >= 1): the first time after the previous crossing
    that the track crosses the line through it along its corner's bisector (last point:
    perpendicular to the last leg); None if never."""
    out = []
    k0 = 0
    for i in range(1, len(pts)):
        p = pts[i]
        d_in = _unit(p[0] - pts[i - 1][0], p[1] - pts[i - 1][1])
        if i + 1 < len(pts):
            d_out = _unit(pts[i + 1][0] - p[0], pts[i + 1][1] - p[1])
            n = _unit(d_in[0] + d_out[0], d_in[1] + d_out[1])
            if n == (0.0, 0.0):
                n = d_in
        else:
            n = d_in
        found = None
        for k in range(k0, len(track) - 1):
            a, b = track[k], track[k + 1]
            sa = (a[1] - p[0]) * n[0] + (a[2] - p[1]) * n[1]
            sb = (b[1] - p[0]) * n[0] + (b[2] - p[1]) * n[1]
            if sa < 0 <= sb and math.hypot(a[1] - p[0], a[2] - p[1]) < 400:
                f = -sa / (sb - sa)
                found = a[0] + f * (b[0] - a[0])
                k0 = k + 1
                break
        out.append(found)
    return out


def _unit(x, y):
    n = math.hypot(x, y)
    return (0.0, 0.0) if n < 1e-12 else (x / n, y / n)


def seg_dist(px, py, a, b):
    dx, dy = b[0] - a[0], b[1] - a[1]
    L2 = dx * dx + dy * dy
    u = 0.0 if L2 < 1e-12 else max(0.0, min(1.0, ((px - a[0]) * dx + (py - a[1]) * dy) / L2))
    return math.hypot(px - a[0] - u * dx, py - a[1] - u * dy)


def metrics(track, pts, t0=0.0, reached=None, first_seq=2):
    """Waypoint crossing times, flown length and cross-track error from t0 to the last
    waypoint's crossing; pts: [start, L1, wp...] (x, y)."""
    tr = [s for s in track if s[0] >= t0]
    cr = crossing_times(tr, pts)
    t_end = cr[-1]
    length, xt, xt_max, n = 0.0, 0.0, 0.0, 0
    segs = list(zip(pts, pts[1:]))
    t_next = -math.inf
    for a, b in zip(tr, tr[1:]):
        if t_end is not None and b[0] > t_end:
            break
        length += math.hypot(b[1] - a[1], b[2] - a[2])
        if b[0] < t_next:  # cross-track error (to the nearest leg) at 10 Hz
            continue
        t_next = b[0] + 0.1 - 1e-6
        d = min(seg_dist(b[1], b[2], p, q) for p, q in segs)
        xt += d * d
        xt_max = max(xt_max, d)
        n += 1
    rel = [None if c is None else round(c - t0, 3) for c in cr]
    out = dict(cross_s=rel, end_s=rel[-1], length_m=round(length, 1), xtrack_rms_m=round(math.sqrt(xt / max(n, 1)), 2),
               xtrack_max_m=round(xt_max, 2))
    if reached is not None:
        out["reached_s"] = {str(s): round(t - t0, 3) for s, t in reached if s >= first_seq}
    return out


def circle_radius(track, center, t0, t1):
    """Mean distance from `center` of the track between t0 and t1."""
    r = [math.hypot(s[1] - center[0], s[2] - center[1]) for s in track if t0 <= s[0] <= t1]
    return sum(r) / len(r) if r else None




def speed_response(track, t0, t_change, target, tol=0.5):
    """Seconds from `t_change` until the EAS stays within `tol` of `target` for 3 s."""
    tr = [s for s in track if s[0] >= t_change]
    for i, s in enumerate(tr):
        if abs(s[7] - target) <= tol and all(abs(u[7] - target) <= tol for u in tr[i:] if u[0] <= s[0] + 3.0):
            return round(s[0] - t_change, 2)
    return None


def summarize(name, case, items, home, track, t0, reached):
    pts = item_points(items, home)
    m = metrics(track, pts, t0, reached)
    if name.startswith("speed") and reached:
        seqs = {s: t for s, t in reached}
        out = []
        for k, w in enumerate(case["wps"]):
            if not is_wp(w) and w["cmd"] == 178:
                seq = 3 + k
                if seq in seqs:
                    out.append(speed_response(track, t0, seqs[seq], w["p2"]))
        m["speed_settle_s"] = out
    if name.startswith("circle"):
        # pts: start, L1, the circle's entry, its n waypoints (the last = the entry), the exit
        ring = pts[3:-1]
        centre = (sum(p[0] for p in ring) / len(ring), sum(p[1] for p in ring) / len(ring))
        cr = m["cross_s"]
        # steady part: the second half of the circle (cross_s[0] is L1, [1] the circle's entry)
        n = len(ring)
        i0, i1 = 1 + n // 2, 1 + n
        if cr[i0] is not None and cr[i1] is not None:
            m["flown_radius_m"] = round(circle_radius(track, centre, t0 + cr[i0], t0 + cr[i1]), 2)
    return m


def decimate(track, t0, hz=2.0):
    """[t, x, y, z, eas, roll deg] at `hz` from t0, for inspection (metrics use the full track)."""
    out, nxt = [], t0
    for s in track:
        if s[0] + 1e-9 >= nxt:
            out.append([round(s[0] - t0, 2), round(s[1], 1), round(s[2], 1), round(s[3], 1), round(s[7], 2),
                        round(math.degrees(s[8]), 1)])
            nxt = s[0] + 1.0 / hz - 1e-6
    return out


# -- commands ----------------------------------------------------------------------------------------
def record_one(name, case, wind, instance):
    raw = fly_arduplane(name, case, wind, instance)
    origin, track = ap_track(raw)
    st = start_state(track, wind)
    t0 = st["t"]
    m = summarize(name, case, raw["items"], raw["home"], track, t0, raw["reached"])
    return dict(name=name, wind=wind, home=raw["home"], items=raw["items"], start={k: round(v, 4) for k, v in st.items()},
                metrics=m, track=decimate(track, t0), texts=[(round(t - t0, 3), s) for t, s in raw["texts"] if t >= t0],
                wall_s=round(raw["wall_s"], 1))


def stub_one(case, rec):
    st = dict(rec["start"])
    st["t"] = 0.0
    items = rec.get("items")
    if items is None:  # recorded before items were stored: rebuilt as they were made then (WGS84)
        items = case_items(geo.Origin(*rec["home"]), case["wps"])
    res = fly_stub(case, items, rec["wind"], st, rec["home"])
    return summarize(rec["name"], case, items, rec["home"], res["track"], 0.0, res["reached"]), res


def selected(pattern, wind_only=False, calm_only=False):
    out = []
    for name, case in cases().items():
        if pattern and not any(fnmatch.fnmatch(name, p) for p in pattern.split(",")):
            continue
        for wind in (False, True):
            if (wind and calm_only) or (not wind and wind_only):
                continue
            out.append((name, case, wind))
    return out


def _on_signal(signum, _frame):
    from ap_sitl import stop_all
    stop_all()
    print(f"compare_flight: stopped by signal {signum}; every ArduPlane instance killed", file=sys.stderr)
    os._exit(128 + signum)


def cmd_record(a):
    todo = selected(a.cases, a.wind_only, a.calm_only)
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _on_signal)
        signal.signal(signal.SIGINT, _on_signal)
    old = {}
    if os.path.exists(a.out):
        for r in json.load(open(a.out))["cases"]:
            old[(r["name"], r["wind"])] = r
    instances = list(range(10, 10 + a.jobs))
    results = {}

    def work(job):
        i, (name, case, wind) = job
        inst = instances[i % len(instances)]
        for attempt in range(2):
            try:
                r = record_one(name, case, wind, inst)
                print(f"recorded {name} wind={wind} on -I {inst} in {r['wall_s']} s: end {r['metrics']['end_s']} s",
                      flush=True)
                return r
            except Exception as e:  # noqa: BLE001 - a flaky boot is retried once, then reported
                print(f"{name} wind={wind}: {e}", file=sys.stderr, flush=True)
        return None

    # one worker per instance: job i runs on instance i % jobs, and a worker takes every jobs-th job
    def lane(k):
        for i in range(k, len(todo), len(instances)):
            r = work((i, todo[i]))
            if r is not None:
                results[(r["name"], r["wind"])] = r

    with ThreadPoolExecutor(len(instances)) as ex:
        list(ex.map(lane, range(len(instances))))
    old.update(results)
    order = {(n, w): i for i, (n, _, w) in enumerate(selected(None))}
    out = sorted(old.values(), key=lambda r: order.get((r["name"], r["wind"]), 1e9))
    doc = dict(about="ArduPlane 4.5.6 SITL (plane.parm, speedup 10) flying sitl/tools/compare_flight.py's cases; "
                     "times in s from the start state, lengths in m", wind=dict(speed=WIND[0], from_deg=WIND[1]),
               cases=out)
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    with open(a.out, "w") as f:
        json.dump(doc, f, separators=(",", ":"))
    missing = [n for n, _, w in todo if (n, w) not in results]
    if missing:
        print(f"not recorded: {missing}", file=sys.stderr)
        return 1
    return 0


def compare_all(golden, pattern=None):
    doc = json.load(open(golden))
    allc = cases()
    rows = []
    for rec in doc["cases"]:
        if pattern and not any(fnmatch.fnmatch(rec["name"], p) for p in pattern.split(",")):
            continue
        case = allc[rec["name"]]
        sm, _ = stub_one(case, rec)
        rows.append((rec, sm))
    return rows


def fmt_table(rows):
    lines = ["| case | wind | ArduPlane end s | stub end s | diff s | diff % | max wp diff s | length AP / stub m | "
             "xtrack max AP / stub m | flown radius AP / stub m |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for rec, sm in rows:
        am = rec["metrics"]
        ea, es = am["end_s"], sm["end_s"]
        d = None if ea is None or es is None else es - ea
        wd = [abs(b - a) for a, b in zip(am["cross_s"], sm["cross_s"]) if a is not None and b is not None]
        rad = ""
        if "flown_radius_m" in am or "flown_radius_m" in sm:
            rad = f"{am.get('flown_radius_m')} / {sm.get('flown_radius_m')}"
        lines.append(f"| {rec['name']} | {'5' if rec['wind'] else '0'} | {ea} | {es} | "
                     f"{'' if d is None else f'{d:+.2f}'} | {'' if d is None else f'{100 * d / ea:+.2f}'} | "
                     f"{max(wd) if wd else '':.2f} | {am['length_m']} / {sm['length_m']} | "
                     f"{am['xtrack_max_m']} / {sm['xtrack_max_m']} | {rad} |")
    return "\n".join(lines)


def cmd_compare(a):
    rows = compare_all(a.golden, a.cases)
    print(fmt_table(rows))
    if a.json:
        with open(a.json, "w") as f:
            json.dump([dict(name=r["name"], wind=r["wind"], arduplane=r["metrics"], stub=s) for r, s in rows], f, indent=1)
    return 0


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record", help="fly the cases with ArduPlane SITL and write the golden data")
    r.add_argument("--cases", help="comma-separated glob patterns of case names (default: all)")
    r.add_argument("--wind-only", action="store_true")
    r.add_argument("--calm-only", action="store_true")
    r.add_argument("--jobs", type=int, default=3, help="ArduPlane instances at once (-I 10..)")
    r.add_argument("--out", default=GOLDEN)
    c = sub.add_parser("compare", help="fly the stub from the recorded start states and print the table")
    c.add_argument("--golden", default=GOLDEN)
    c.add_argument("--cases")
    c.add_argument("--json", help="also write the figures here")
    a = p.parse_args(argv)
    if a.cmd == "record":
        if not 1 <= a.jobs <= 10:
            raise SystemExit("--jobs: 1..10 (instances -I 10..19)")
        return cmd_record(a)
    return cmd_compare(a)


if __name__ == "__main__":
    sys.exit(main())
