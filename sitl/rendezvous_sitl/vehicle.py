"""The stub aircraft: ArduPlane-like modes, commands, mission execution and telemetry.

Sans-IO: `handle(msg, wall_ms)` consumes a decoded message, `tick(wall_ms)` runs protocol
timers, `step(dt)` advances simulated time (physics, mission, telemetry); whatever is to be
sent accumulates in `outbox` and log events in `events` (both drained by the caller).

Flight before AUTO (or while disarmed, or in MANUAL/FBWA/CRUISE-like modes): it flies
straight on, holding the heading and altitude it had when it entered that state, at its
commanded airspeed, like an aircraft handed over in cruise. LOITER/CIRCLE/GUIDED circle
the position where the mode was entered; RTL circles home. In AUTO and armed it flies the
mission from item 1 (item 0 is home); at the end of the mission it switches to RTL, as
ArduPlane does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from . import geo
from .apmodel import ApAircraft, ApParams, Wind
from .mav import MissionCurrent, mavlink
from .mission import MissionServer
from .model import Aircraft, Limits, State, carrot_on_circle, carrot_on_path3d, carrot_polyline, clamp, wrap_pi

MANUAL, CIRCLE, STABILIZE, FBWA, FBWB, CRUISE, AUTO, RTL, LOITER, GUIDED = 0, 1, 2, 5, 6, 7, 10, 11, 12, 15
MODE_NAMES = {MANUAL: "MANUAL", CIRCLE: "CIRCLE", STABILIZE: "STABILIZE", FBWA: "FBWA", FBWB: "FBWB",
              CRUISE: "CRUISE", AUTO: "AUTO", RTL: "RTL", LOITER: "LOITER", GUIDED: "GUIDED"}
STRAIGHT_MODES = {MANUAL, STABILIZE, FBWA, FBWB, CRUISE}
CIRCLE_MODES = {CIRCLE, LOITER, GUIDED}

C = mavlink
NAV_WAYPOINT = C.MAV_CMD_NAV_WAYPOINT
NAV_LOITER_UNLIM = C.MAV_CMD_NAV_LOITER_UNLIM
NAV_LOITER_TURNS = C.MAV_CMD_NAV_LOITER_TURNS
NAV_LOITER_TIME = C.MAV_CMD_NAV_LOITER_TIME
NAV_RTL = C.MAV_CMD_NAV_RETURN_TO_LAUNCH
NAV_TAKEOFF = C.MAV_CMD_NAV_TAKEOFF
DO_CHANGE_SPEED = C.MAV_CMD_DO_CHANGE_SPEED
DO_JUMP = C.MAV_CMD_DO_JUMP

# Telemetry streams: message id -> default interval (ms of simulated time)
DEFAULT_INTERVALS = {0: 1000, 1: 1000, 24: 200, 30: 100, 33: 100, 42: 1000, 74: 250, 242: 5000}


def is_nav(cmd: int) -> bool:
    return cmd < C.MAV_CMD_NAV_LAST


@dataclass
class Config:
    sysid: int = 1
    compid: int = 1
    uav_id: str = ""
    origin: geo.Origin = field(default_factory=lambda: geo.Origin(-35.363262, 149.165237, 584.0))
    home: tuple[float, float, float] | None = None  # (lat, lon, alt AMSL); default: the origin
    start: tuple[float, float, float] = (0.0, 0.0, 100.0)  # ENU
    heading_deg: float = 0.0
    airspeed: float = 20.0
    limits: Limits = field(default_factory=Limits)
    wind_n: float = 0.0
    wind_e: float = 0.0
    wp_radius: float = 10.0  # NAV_WAYPOINT param2 = 0 uses this
    loiter_radius: float = 60.0
    rtl_alt: float | None = None  # relative to home; None keeps the current altitude
    gps_delay_s: float = 2.0
    request_int: bool = False
    ardupilot_readback: bool = True
    rerequest_ms: int = 1000
    ack_delay_ms: int = 0
    armed: bool = False
    mode: int = MANUAL
    # until the mission first runs: "straight" on (cruise hand-over), "circle" through the start
    # state (clockwise, --loiter-radius), or "freeze" at the start state (a test aid)
    idle: str = "straight"
    # "ap": ArduPlane's own guidance and control (L1, TECS, its SITL airframe; apmodel.py) in
    # every mode; "paper3d": the paper's point mass turning toward a 3-D carrot on the
    # waypoint polyline within the inclined-plane bound (no climb/sink limit), with a
    # horizontal pursuit law for loiter, RTL and the idle modes (model.py)
    guidance: str = "ap"
    ap: ApParams = field(default_factory=ApParams)  # guidance "ap": ArduPlane's parameters
    gust_std: float = 0.0  # m/s, per axis (east, north, up)
    gust_tau: float = 2.0  # s, correlation time of the gusts
    wind_seed: int | None = None


class Vehicle:
    def __init__(self, cfg: Config, t0: float = 0.0):
        """`t0`: simulated time at start (a shared epoch for several stubs; default 0 = boot)."""
        self.cfg = cfg
        self.ap = cfg.guidance == "ap"
        # "ap" lives in ArduPilot SITL's flat world (its lat/lon <-> metres), the paper model in WGS84
        self.origin = geo.ArduPilotOrigin(cfg.origin.lat, cfg.origin.lon, cfg.origin.alt_m) if self.ap else cfg.origin
        self.home = cfg.home or (cfg.origin.lat, cfg.origin.lon, cfg.origin.alt_m)
        self.home_enu = self.origin.geodetic_to_enu(*self.home)
        sx, sy, sz = cfg.start
        if self.ap:
            wind = Wind(cfg.wind_e, cfg.wind_n, cfg.gust_std, cfg.gust_tau, cfg.wind_seed)
            self.ac = ApAircraft(sx, sy, sz, math.radians(cfg.heading_deg), cfg.airspeed, cfg.ap, wind=wind,
                                 origin_alt=cfg.origin.alt_m, curved=False)
            st = self.ac.state
        else:
            st = State(sx, sy, sz, math.radians(cfg.heading_deg) % (2 * math.pi), cfg.airspeed)
            self.ac = Aircraft(st, cfg.limits, wind_e=cfg.wind_e, wind_n=cfg.wind_n, airspeed_cmd=cfg.airspeed)
        self.server = MissionServer(cfg.sysid, cfg.compid, request_int=cfg.request_int,
                                    ardupilot_readback=cfg.ardupilot_readback, rerequest_ms=cfg.rerequest_ms,
                                    ack_delay_ms=cfg.ack_delay_ms)
        self.sim_t = t0
        self.t0 = t0
        self.outbox: list = []
        self.events: list[dict] = []
        self.mode = cfg.mode
        self.armed = cfg.armed
        self.intervals = dict(DEFAULT_INTERVALS)
        self.next_due = {k: 0.0 for k in self.intervals}
        self.gps_fix = False
        # flight state
        self.hold_heading = st.heading
        self.hold_h = self.origin.enu_to_geodetic(sx, sy, sz)[2]  # geodetic height to hold
        self.circle: tuple[float, float, float, float, bool] | None = None  # cx, cy, height, r, cw
        # mission execution
        self.cur = 0
        self.mission_state = "not_started"  # not_started | active | complete
        self.auto_active = False
        self.flown = False  # the mission has run at least once (ends the idle behaviour)
        self.prev = (sx, sy, sz)
        self.prev2 = None
        self.closest = (math.inf, 0.0)
        self.loiter_since: float | None = None
        self.jump_counts: dict[int, int] = {}
        self.watch: list[list] = []  # [seq, command, (x, y, z), best_d, best_t, best_p, since]
        self._seen_change = self.server.changed
        self._enu_cache: dict[int, tuple[float, float, float]] = {}
        self._ap_key = None  # guidance "ap": what the autopilot was last told to fly
        self._last_reached = None  # (sim_t, message) of the last MISSION_ITEM_REACHED queued
        self._event("boot", mode=MODE_NAMES.get(self.mode, str(self.mode)), armed=self.armed,
                    heading_deg=cfg.heading_deg, airspeed=cfg.airspeed)
        self._update_auto()  # --mode AUTO --armed: fly the (empty, so RTL) mission at once

    # -- small helpers -------------------------------------------------------------------
    @property
    def sim_ms(self) -> int:
        return int(round(self.sim_t * 1000.0))

    def pos_geodetic(self):
        s = self.ac.state
        return self.origin.enu_to_geodetic(s.x, s.y, s.z)

    def _event(self, name: str, **kw):
        s = self.ac.state
        lat, lon, alt = self.pos_geodetic()
        ev = {"event": name, "uav": self.cfg.uav_id, "sysid": self.cfg.sysid,
              "sim_time_s": round(self.sim_t, 3), "time_boot_ms": self.sim_ms,
              "enu": [round(s.x, 3), round(s.y, 3), round(s.z, 3)],
              "lat": round(lat, 8), "lon": round(lon, 8), "alt": round(alt, 3)}
        ev.update(kw)
        self.events.append(ev)

    def _send(self, msg):
        self.outbox.append(msg)

    def statustext(self, text: str, severity: int = C.MAV_SEVERITY_INFO):
        self._send(C.MAVLink_statustext_message(severity, text.encode()[:50], 0, 0))

    def drain(self) -> list:
        out, self.outbox = self.outbox, []
        return out

    # -- mission geometry ------------------------------------------------------------------
    @property
    def items(self):
        return self.server.items

    def item_enu(self, seq: int) -> tuple[float, float, float]:
        if seq in self._enu_cache:
            return self._enu_cache[seq]
        it = self.items[seq]
        s = self.ac.state
        if it.x == 0 and it.y == 0:
            e, n = s.x, s.y
            lat, lon, _ = self.pos_geodetic()
        else:
            lat, lon = it.x / 1e7, it.y / 1e7
        if it.frame in (0, 5):
            h = it.z
        else:  # relative (and terrain, treated as relative) to home
            h = self.home[2] + it.z
        if it.x == 0 and it.y == 0 and it.z == 0:
            r = (s.x, s.y, s.z)
        else:
            r = self.origin.geodetic_to_enu(lat, lon, h)
        self._enu_cache[seq] = r
        return r

    def _following_points(self, seq: int, limit: int = 12, dims: int = 2) -> list[tuple]:
        pts = []
        j = seq + 1
        while j < len(self.items) and len(pts) < limit:
            it = self.items[j]
            if is_nav(it.command):
                if it.command != NAV_WAYPOINT:
                    break
                p = self.item_enu(j)
                pts.append(p[:dims])
            elif it.command == DO_JUMP:
                break
            j += 1
        return pts

    # -- modes and arming --------------------------------------------------------------------
    def set_mode(self, mode: int) -> bool:
        if mode not in MODE_NAMES:
            return False
        if mode == self.mode:
            return True  # e.g. AUTO while in AUTO: accepted, does nothing (ArduPlane)
        self.mode = mode
        s = self.ac.state
        if mode in STRAIGHT_MODES:
            self._hold_here()
        elif mode in CIRCLE_MODES:
            self.circle = (s.x, s.y, self.pos_geodetic()[2], self._loiter_r(self.loiter_radius), True)
        elif mode == RTL:
            self._set_rtl_circle()
        self._event("mode", mode=MODE_NAMES[mode])
        self._update_auto()
        return True

    def _set_rtl_circle(self):
        rtl_alt = self.cfg.rtl_alt
        radius = self.loiter_radius
        if self.ap:  # ArduPlane: RTL_ALTITUDE above home (-1: keep), circle RTL_RADIUS or WP_LOITER_RAD
            if rtl_alt is None and self.cfg.ap.RTL_ALTITUDE >= 0:
                rtl_alt = self.cfg.ap.RTL_ALTITUDE
            if abs(self.cfg.ap.RTL_RADIUS) > 1:
                radius = self.cfg.ap.RTL_RADIUS
        h = self.pos_geodetic()[2] if rtl_alt is None else self.home[2] + rtl_alt
        self.circle = (self.home_enu[0], self.home_enu[1], h, self._loiter_r(radius), radius >= 0)

    @property
    def loiter_radius(self) -> float:
        """The default loiter/RTL radius (ArduPlane: WP_LOITER_RAD, negative = counter-clockwise)."""
        return self.cfg.ap.WP_LOITER_RAD if self.ap else self.cfg.loiter_radius

    @property
    def wp_radius(self) -> float:
        return self.cfg.ap.WP_RADIUS if self.ap else self.cfg.wp_radius

    def _hold_here(self):
        self.hold_heading, self.hold_h = self.ac.state.heading, self.pos_geodetic()[2]

    def _z_for_height(self, h: float) -> float:
        """ENU z that has geodetic height h at the current horizontal position (level flight
        follows the ellipsoid, not the tangent plane)."""
        lat, lon, _ = self.pos_geodetic()
        return self.origin.geodetic_to_enu(lat, lon, h)[2]

    def _loiter_r(self, r: float) -> float:
        if self.ap:  # ArduPlane flies the radius asked for (scaled by EAS2TAS^2 in apmodel)
            return abs(r)
        lim = self.ac.limits
        rmin = self.ac.state.airspeed ** 2 / (9.80665 * math.tan(lim.bank_max))
        return max(abs(r), 1.2 * rmin)

    def arm(self, on: bool) -> int:
        if on and not self.gps_fix:
            self.statustext("PreArm: GPS 1: Bad fix", C.MAV_SEVERITY_CRITICAL)
            return C.MAV_RESULT_FAILED
        if self.armed != on:
            self.armed = on
            self._event("armed" if on else "disarmed")
            if not on:
                self._hold_here()
            self._update_auto()
        return C.MAV_RESULT_ACCEPTED

    def _update_auto(self):
        active = self.mode == AUTO and self.armed
        if active and not self.auto_active:
            self.auto_active = True
            self.flown = True
            if self.mission_state == "complete" or self.cur < 1:
                self.cur = 1
            self._start_at(self.cur)
        elif not active and self.auto_active:
            self.auto_active = False
            self._hold_here()

    # -- mission execution ---------------------------------------------------------------------
    def _start_at(self, seq: int):
        """Make `seq` current (running DO items up to the next NAV item) from where we are."""
        s = self.ac.state
        self.prev = (s.x, s.y, s.z)
        self.prev2 = None  # the point before prev (3-D carrot polyline), if a waypoint
        if self.ap:  # ArduPlane: no crosstrack on the first leg after a mode change or set-current
            self.ac.reset_crosstrack()
        self._goto(max(seq, 1))

    def _goto(self, seq: int, hops: int = 0):
        j = seq
        while j < len(self.items):
            it = self.items[j]
            if is_nav(it.command):
                if it.command == NAV_TAKEOFF and it.x == 0 and it.y == 0:
                    self._reached(j, 0.0)  # already flying: takeoff completes at once
                    j += 1
                    continue
                self.cur = j
                self.mission_state = "active"
                self.closest = (math.inf, self.sim_t)
                self.loiter_since = None
                self.circle = None
                self._send_current()
                self._event("nav_start", seq=j, command=it.command, target_enu=[round(v, 3) for v in self.item_enu(j)])
                if self.ap:
                    self._ap_begin(j, it)
                return
            target = self._do(j, it)
            self._reached(j, 0.0)
            if target is not None and hops < 100:
                j = target
                hops += 1
            else:
                j += 1
        # mission complete
        self.mission_state = "complete"
        self.cur = max(len(self.items) - 1, 0)
        self._event("mission_complete")
        self.statustext("Mission complete, changing mode to RTL")
        self.set_mode(RTL)

    def _do(self, seq, it):
        """Run a DO/condition item; returns a jump target or None."""
        if it.command == DO_CHANGE_SPEED:
            self.change_speed(it.param1, it.param2)
        elif it.command == DO_JUMP:
            left = self.jump_counts.get(seq, int(it.param2))
            if left != 0:
                if left > 0:
                    self.jump_counts[seq] = left - 1
                return int(it.param1)
        return None

    def change_speed(self, speed_type: float, speed: float) -> bool:
        if speed <= 0:
            return False
        if self.ap:
            lo, hi = self.cfg.ap.AIRSPEED_MIN, self.cfg.ap.AIRSPEED_MAX
        else:
            lo, hi = self.ac.limits.min_airspeed, self.ac.limits.max_airspeed
        v = clamp(speed, lo, hi)
        self.ac.airspeed_cmd = v
        self._event("speed", airspeed_cmd=v, speed_type=int(speed_type))
        return True

    def _reached(self, seq: int, dist: float, how: str = "Reached", text: str | None = None, **kw):
        msg = C.MAVLink_mission_item_reached_message(seq)
        if self.ap and self._last_reached is not None and self._last_reached[0] == self.sim_t:
            # ArduPilot keeps one pending MISSION_ITEM_REACHED per link: of items completing in
            # one navigation tick (a waypoint and the DO items after it) only the last is sent
            try:
                self.outbox.remove(self._last_reached[1])
            except ValueError:
                pass
        self._last_reached = (self.sim_t, msg)
        self._send(msg)
        it = self.items[seq]
        if text is not None:
            self.statustext(text)
        elif is_nav(it.command):
            # ArduPlane truncates the distance; "Passed" when it crossed the finish line outside the radius
            d = int(dist) if self.ap else int(round(dist))
            self.statustext(f"{how} waypoint #{seq} dist {d}m")
        self._send(C.MAVLink_named_value_float_message(self.sim_ms, b"REACH_T", float(self.sim_t)))
        self._event("item_reached", seq=seq, command=it.command, dist_m=round(dist, 3), **kw)

    def _send_current(self):
        self._send(self.make_message(42))

    def set_current(self, seq: int) -> bool:
        if seq < 0 or seq >= len(self.items) or len(self.items) <= 1:
            self.statustext(f"Mission: invalid seq {seq}", C.MAV_SEVERITY_WARNING)
            return False
        self.cur = seq
        self._event("set_current", seq=seq)
        if self.auto_active:
            self._start_at(seq)
        else:
            if self.mission_state == "complete":
                self.mission_state = "not_started"
            self._send_current()
        return True

    def _mission_changed(self):
        self._enu_cache.clear()
        if self.ap and self._ap_key is not None and self._ap_key[0] == "item":
            self._ap_key = None  # re-read the current item (the index is kept, like ArduPlane)
        self.jump_counts.clear()
        self._event("mission_changed", count=len(self.items), opaque_id=self.server.opaque_id)
        if self.auto_active and self.mission_state == "active":
            # ArduPlane keeps flying the old index, now of the new mission.
            if self.cur >= len(self.items) or not is_nav(self.items[self.cur].command):
                self._goto(self.cur)
        elif self.cur >= len(self.items):
            self.cur = 0
            self.mission_state = "not_started"

    def _nav_step(self):
        s = self.ac.state
        it = self.items[self.cur]
        tx, ty, tz = self.item_enu(self.cur)
        d2 = math.hypot(tx - s.x, ty - s.y)
        d3 = math.sqrt(d2 * d2 + (tz - s.z) ** 2)
        if d3 < self.closest[0]:
            self.closest = (d3, self.sim_t)
        if it.command == NAV_WAYPOINT or it.command == NAV_TAKEOFF or it.command not in (
                NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_LOITER_TURNS, NAV_RTL):
            self._nav_step3d(it, (tx, ty, tz), d3)
            return
        if it.command == NAV_RTL:
            if self.circle is None:
                self._set_rtl_circle()
        elif self.circle is None:
            r = it.param3  # loiter radius; negative: counter-clockwise
            cw = not (r < 0)
            h = self.origin.enu_to_geodetic(tx, ty, tz)[2]
            self.circle = (tx, ty, h, self._loiter_r(abs(r) if r else self.cfg.loiter_radius), cw)
        self._circle_step()
        cx, cy, _, r, _ = self.circle[:5]
        if self.loiter_since is None and math.hypot(s.x - cx, s.y - cy) <= 1.1 * r:
            self.loiter_since = self.sim_t
            self._event("loiter_enter", seq=self.cur, radius_m=round(r, 3))
        if it.command in (NAV_LOITER_TIME, NAV_LOITER_TURNS) and self.loiter_since is not None:
            dur = it.param1 if it.command == NAV_LOITER_TIME else it.param1 * 2 * math.pi * r / max(s.airspeed, 1.0)
            if self.sim_t - self.loiter_since >= dur:
                self.prev, self.prev2 = (s.x, s.y, s.z), None
                self._reached(self.cur, d2)
                self._goto(self.cur + 1)

    def _nav_step3d(self, it, t, d3):
        """A waypoint leg with 3-D guidance: carrot on the 3-D polyline, switching on the 3-D
        acceptance radius or on passing the plane through the waypoint perpendicular to the leg."""
        ac, s = self.ac, self.ac.state
        p = self.prev
        pts = [p, t] + self._following_points(self.cur, dims=3)
        lim = ac.limits
        if lim.chord_shift > 0:
            pts = carrot_polyline([self.prev2 or p] + pts, lim.blend_angle3d, lim.chord_shift)[1:]
        chord = math.dist(pts[0], pts[1])
        if len(pts) > 2:
            chord = min(chord, math.dist(pts[1], pts[2]))
        c, _ = carrot_on_path3d((s.x, s.y, s.z), pts, ac.lookahead3d(chord), lim.blend_angle3d)
        ac.mode3d = True
        ac.pursue3d(*c)
        radius = it.param2 if (it.command == NAV_WAYPOINT and it.param2 > 0) else self.cfg.wp_radius
        leg = (t[0] - p[0], t[1] - p[1], t[2] - p[2])
        seg = math.sqrt(leg[0] ** 2 + leg[1] ** 2 + leg[2] ** 2)
        passed = seg > 1e-3 and ((s.x - t[0]) * leg[0] + (s.y - t[1]) * leg[1] + (s.z - t[2]) * leg[2]) >= 0.0
        if d3 <= radius or passed:
            self._reached(self.cur, d3, closest_m=round(self.closest[0], 3),
                          closest_sim_time_s=round(self.closest[1], 3), by="radius" if d3 <= radius else "plane")
            self.watch.append([self.cur, it.command, t, math.inf, self.sim_t, None, self.sim_t])
            self.prev2, self.prev = p, t
            self._goto(self.cur + 1)

    def _watch_step(self, p0, p1, t0, dt):
        """Closest approach to recently reached waypoints, interpolated within the step."""
        keep = []
        for w in self.watch:
            seq, cmd, c, best, best_t, best_p, since = w
            d = [p1[i] - p0[i] for i in range(3)]
            dd = sum(v * v for v in d)
            u = 0.0 if dd < 1e-12 else clamp(sum((c[i] - p0[i]) * d[i] for i in range(3)) / dd, 0.0, 1.0)
            q = [p0[i] + u * d[i] for i in range(3)]
            dist = math.dist(q, c)
            if dist < best:
                w[3], w[4], w[5] = dist, t0 + u * dt, q
            far = math.dist(p1, c)
            if far > w[3] + 2.0 or self.sim_t - since > 120.0:
                self._event("closest_approach", seq=seq, command=cmd, dist_m=round(w[3], 3),
                            at_sim_time_s=round(w[4], 4), at_enu=[round(v, 3) for v in w[5]])
            else:
                keep.append(w)
        self.watch = keep

    def _circle_step(self):
        ac, s = self.ac, self.ac.state
        cx, cy, h, r, cw = self.circle[:5]
        px, py = carrot_on_circle(s.x, s.y, cx, cy, r, cw, ac.lookahead())
        ac.pursue(px, py)
        ac.hold_altitude(self._z_for_height(h))

    # -- ArduPlane guidance (guidance "ap") ------------------------------------------------------
    def _next_nav_point(self, seq: int):
        """(x, y) of the NAV item after `seq` (ArduPlane's next ground course), None if none."""
        j, hops = seq + 1, 0
        while j < len(self.items) and hops < 100:
            it = self.items[j]
            if is_nav(it.command):
                if it.x == 0 and it.y == 0:
                    return None
                p = self.item_enu(j)
                return p[0], p[1]
            if it.command == DO_JUMP and int(it.param2) != 0:
                j, hops = int(it.param1), hops + 1
                continue
            j += 1
        return None

    def _ap_target(self, seq: int):
        """(x, y, height above the origin's ellipsoid height): ArduPlane holds altitudes, not ENU z."""
        x, y, z = self.item_enu(seq)
        return x, y, self.origin.enu_to_geodetic(x, y, z)[2] - self.origin.alt_m

    def _ap_begin(self, seq: int, it):
        """ArduPlane's start of a NAV item (set_next_WP and friends)."""
        ac = self.ac
        cmd = it.command
        if cmd == NAV_RTL:
            self._set_rtl_circle()
            self._ap_circle(from_here=True)
        elif cmd in (NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_LOITER_TURNS):
            # radii as AP_Mission stores them: whole metres, above 255 m in tens (turns)
            r = abs(it.param3)
            r = 0.0 if cmd == NAV_LOITER_TIME else (float(int(r)) if r <= 255 or cmd != NAV_LOITER_TURNS else 10.0 * int(r / 10))
            goal = {NAV_LOITER_TIME: "time", NAV_LOITER_TURNS: "turns"}.get(cmd, "unlim")
            ac.begin_loiter(self._ap_target(seq), r, -1 if it.param3 < 0 else 1, seq=seq, goal=goal,
                            turns=max(it.param1, 0.0), time_s=max(it.param1, 0.0), xtrack_exit=it.param4 > 0,
                            following=self._next_nav_point(seq))
            self._ap_key = ("item", seq)
        else:
            wp = cmd == NAV_WAYPOINT
            ac.begin_waypoint(self._ap_target(seq), accept=it.param2 if wp else 0.0, passby=it.param3 if wp else 0.0,
                              following=self._next_nav_point(seq), seq=seq)
            self._ap_key = ("item", seq)

    def _ap_circle(self, from_here: bool = True):
        """Loiter about self.circle (LOITER/CIRCLE/GUIDED/RTL modes, the RTL item, idle circle)."""
        if getattr(self, "_ap_key", None) == ("circle", self.circle):
            return
        cx, cy, h, r, cw = self.circle[:5]
        self.ac.begin_loiter((cx, cy, h - self.origin.alt_m), r, 1 if cw else -1, from_here=from_here)
        self._ap_key = ("circle", self.circle)

    def _ap_hold(self):
        key = ("hold", self.hold_heading, self.hold_h)
        if getattr(self, "_ap_key", None) != key:
            self.ac.begin_heading(self.hold_heading, self.hold_h - self.origin.alt_m)
            self._ap_key = key

    def _ap_step(self, dt: float):
        ac, s = self.ac, self.ac.state
        mission = self.auto_active and self.mission_state == "active" and self.cur < len(self.items)
        if mission:
            it = self.items[self.cur]
            if self._ap_key != ("item", self.cur) and it.command != NAV_RTL:
                self._ap_begin(self.cur, it)
        elif self.mode in CIRCLE_MODES or self.mode == RTL or (self.mode == AUTO and self.armed):
            if self.circle is None:
                self._set_rtl_circle()
            self._ap_circle()
        elif not self.flown and self.cfg.idle == "freeze":
            self.sim_t += dt
            self._after_step()
            return
        elif not self.flown and self.cfg.idle == "circle":
            if self.circle is None or self.circle[5:] != ("idle",):
                r = abs(self.loiter_radius)
                cx, cy = s.x + r * math.cos(s.heading), s.y - r * math.sin(s.heading)
                self.circle = (cx, cy, self.pos_geodetic()[2], r, True, "idle")
            self._ap_circle()
        else:
            self._ap_hold()
        p0, t_prev = (s.x, s.y, s.z), self.sim_t
        done = ac.step(dt)
        self.sim_t += dt
        if mission:
            self._ap_mission_after(done)
        if self.watch:
            self._watch_step(p0, (s.x, s.y, s.z), t_prev, dt)
        self._after_step()

    def _ap_mission_after(self, done):
        s = self.ac.state
        it = self.items[self.cur]
        t = self.item_enu(self.cur)
        d3 = math.dist((s.x, s.y, s.z), t)
        if d3 < self.closest[0]:
            self.closest = (d3, self.sim_t)
        leg = self.ac.leg
        if leg is not None and leg.kind == "loiter":
            if self.loiter_since is None and leg.started_loiter:
                self.loiter_since = self.sim_t
                self._event("loiter_enter", seq=self.cur, radius_m=round(leg.radius * self.ac.ap_e2t() ** 2, 3))
            if done is not None:
                self.prev, self.prev2 = (s.x, s.y, s.z), None
                text = "Loiter time complete" if it.command == NAV_LOITER_TIME else "Loiter orbits complete"
                self._reached(self.cur, done[1], text=text)
                self._goto(self.cur + 1)
            return
        if done is not None:
            how, dist = done
            self._reached(self.cur, dist, how=how, closest_m=round(self.closest[0], 3),
                          closest_sim_time_s=round(self.closest[1], 3), by="radius" if how == "Reached" else "plane")
            self.watch.append([self.cur, it.command, t, math.inf, self.sim_t, None, self.sim_t])
            self.prev2, self.prev = self.prev, t
            self._goto(self.cur + 1)

    # -- physics and telemetry -------------------------------------------------------------------
    def step(self, dt: float):
        if self.server.changed != self._seen_change:
            self._seen_change = self.server.changed
            self._mission_changed()
        if self.ap:
            self._ap_step(dt)
            return
        ac = self.ac
        ac.mode3d = False
        if self.auto_active and self.mission_state == "active" and self.cur < len(self.items):
            self._nav_step()
        elif self.mode in CIRCLE_MODES or self.mode == RTL or (self.mode == AUTO and self.armed):
            if self.circle is None:
                self._set_rtl_circle()
            self._circle_step()
        elif not self.flown and self.cfg.idle == "freeze":
            self.sim_t += dt  # the aircraft waits at its start state; time and telemetry go on
            self._after_step()
            return
        elif not self.flown and self.cfg.idle == "circle":
            if self.circle is None or self.circle[5:] != ("idle",):
                st = ac.state
                r = self._loiter_r(self.cfg.loiter_radius)
                cx, cy = st.x + r * math.cos(st.heading), st.y - r * math.sin(st.heading)
                self.circle = (cx, cy, self.pos_geodetic()[2], r, True, "idle")
            self._circle_step()
        else:
            ac.hold_heading(self.hold_heading)
            ac.hold_altitude(self._z_for_height(self.hold_h))
        s = ac.state
        p0, t_prev = (s.x, s.y, s.z), self.sim_t
        ac.step(dt)
        self.sim_t += dt
        if self.watch:
            self._watch_step(p0, (s.x, s.y, s.z), t_prev, dt)
        self._after_step()

    def _after_step(self):
        if not self.gps_fix and self.sim_t - self.t0 >= self.cfg.gps_delay_s:
            self.gps_fix = True
            self.server.set_home(self.home)
            self._event("gps_fix")
            self._send(self.home_position())
        self._telemetry()

    def _telemetry(self):
        t_ms = self.sim_t * 1000.0
        for mid, interval in self.intervals.items():
            if interval <= 0:
                continue
            if t_ms + 1e-6 >= self.next_due[mid]:
                # keep the phase; after a gap (start, rate change) restart from now, no burst
                nd = self.next_due[mid] + interval
                self.next_due[mid] = nd if nd > t_ms else t_ms + interval
                msg = self.make_message(mid)
                if msg is not None:
                    self._send(msg)

    def make_message(self, mid: int):
        s, ac = self.ac.state, self.ac
        ms = self.sim_ms
        if mid == 0:
            base = C.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            if self.armed:
                base |= C.MAV_MODE_FLAG_SAFETY_ARMED
            if self.mode == MANUAL:
                base |= C.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
            else:
                base |= C.MAV_MODE_FLAG_STABILIZE_ENABLED
            if self.mode in (AUTO, RTL, LOITER, GUIDED, CIRCLE):
                base |= C.MAV_MODE_FLAG_GUIDED_ENABLED
            if self.mode == AUTO:
                base |= C.MAV_MODE_FLAG_AUTO_ENABLED
            status = C.MAV_STATE_ACTIVE if self.armed else C.MAV_STATE_STANDBY
            return C.MAVLink_heartbeat_message(C.MAV_TYPE_FIXED_WING, C.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                               base, self.mode, status, 3)
        ve, vn, vz = ac.ground_velocity()
        cog = math.degrees(ac.course()) % 360.0
        lat, lon, alt = self.pos_geodetic()
        if not self.gps_fix:
            lat = lon = 0.0
        if mid == 33:
            rel = alt - self.home[2]
            if not self.gps_fix:
                alt = rel = 0.0
            return C.MAVLink_global_position_int_message(
                ms, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
                int(round(rel * 1000)), int(round(vn * 100)), int(round(ve * 100)), int(round(-vz * 100)),
                int(round(math.degrees(s.heading) * 100)) % 36000)
        if mid == 24:
            fix = 3 if self.gps_fix else 1
            return C.MAVLink_gps_raw_int_message(
                ms * 1000, fix, int(round(lat * 1e7)), int(round(lon * 1e7)),
                int(round(alt * 1000)) if self.gps_fix else 0, 121, 200,
                int(round(ac.ground_speed() * 100)), int(round(cog * 100)) % 36000,
                10 if self.gps_fix else 0)
        if mid == 30:
            pitch = s.pitch if self.ap else math.asin(clamp(s.vz / max(s.airspeed, 1e-3), -1.0, 1.0))
            return C.MAVLink_attitude_message(ms, s.bank, pitch, wrap_pi(s.heading), 0.0, 0.0, s.turn_rate)
        if mid == 74:
            if self.ap:  # ArduPlane's VFR_HUD airspeed is the sensor's (equivalent) airspeed
                thr, asp = int(round(100 * s.throttle)), ac.eas()
            else:
                thr, asp = int(clamp(50 + 10 * (ac.airspeed_cmd - s.airspeed) + 8 * s.vz, 0, 100)), s.airspeed
            return C.MAVLink_vfr_hud_message(asp, ac.ground_speed(), int(round(math.degrees(s.heading))) % 360,
                                             thr, alt, s.vz)
        if mid == 1:
            sensors = 0x0020FC2F  # gyro, accel, mag, baro, GPS, rate/attitude/yaw/xy/z control, motors
            return C.MAVLink_sys_status_message(sensors, sensors, sensors, 150, 12600, 1000, 95,
                                                0, 0, 0, 0, 0, 0)
        if mid == 42:
            n = len(self.items)
            state = (C.MISSION_STATE_NO_MISSION if n <= 1 else C.MISSION_STATE_COMPLETE if self.mission_state == "complete"
                     else C.MISSION_STATE_NOT_STARTED if self.mission_state == "not_started"
                     else C.MISSION_STATE_ACTIVE if self.auto_active else C.MISSION_STATE_PAUSED)
            self.server.current = self.cur
            return MissionCurrent(self.cur, max(n - 1, 0), state, 1 if self.mode == AUTO else 2,
                                  self.server.opaque_id, 0, 0)
        if mid == 242:
            return self.home_position() if self.gps_fix else None
        if mid == 148:
            return self.autopilot_version()
        return None

    def autopilot_version(self):
        caps = (C.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | C.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | C.MAV_PROTOCOL_CAPABILITY_MISSION_INT | C.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | C.MAV_PROTOCOL_CAPABILITY_MAVLINK2)  # no fence/rally transfers here
        version = (4 << 24) | (6 << 16) | (0 << 8) | 255  # "4.6.0 official", like a recent ArduPlane
        return C.MAVLink_autopilot_version_message(caps, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                                   0x1209, 0x5741, self.cfg.sysid, [0] * 18)

    def home_position(self):
        lat, lon, alt = self.home
        return C.MAVLink_home_position_message(
            int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
            # local position of home in MAVLink's NED local frame about the mission origin
            self.home_enu[1], self.home_enu[0], -self.home_enu[2], [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
            self.sim_ms * 1000)

    # -- inbound ---------------------------------------------------------------------------------
    def tick(self, wall_ms: int):
        for m in self.server.tick(wall_ms):
            self._send(m)

    def handle(self, m, wall_ms: int):
        t = m.get_type()
        if t.startswith("MISSION_") and t not in ("MISSION_SET_CURRENT", "MISSION_ACK"):
            for out in self.server.handle(m, wall_ms):
                self._send(out)
            if self.server.changed != self._seen_change:
                self._seen_change = self.server.changed
                self._mission_changed()
            return
        ts = getattr(m, "target_system", 0)
        if ts not in (0, self.cfg.sysid):
            return
        tc = getattr(m, "target_component", 0)
        if t == "MISSION_SET_CURRENT":
            self.set_current(m.seq)
        elif t in ("COMMAND_LONG", "COMMAND_INT"):
            if tc not in (0, self.cfg.compid):
                return
            res = self.command(m)
            self._send(C.MAVLink_command_ack_message(m.command, res, 0, 0, m.get_srcSystem(), m.get_srcComponent()))
            if res == C.MAV_RESULT_ACCEPTED and m.command == C.MAV_CMD_REQUEST_MESSAGE:
                msg = self.make_message(int(m.param1)) if int(m.param1) != 242 else self.home_position()
                if msg is not None:
                    self._send(msg)
            if res == C.MAV_RESULT_ACCEPTED and m.command == C.MAV_CMD_GET_HOME_POSITION:
                self._send(self.home_position())
            if res == C.MAV_RESULT_ACCEPTED and m.command == C.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
                self._send(self.autopilot_version())
        elif t == "SET_MODE":
            if m.base_mode & C.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                self.set_mode(m.custom_mode)
        elif t == "REQUEST_DATA_STREAM":
            self._data_stream(m)
        elif t in ("PARAM_REQUEST_READ", "PARAM_REQUEST_LIST", "PARAM_SET"):
            self._param(m)

    def command(self, m) -> int:
        cmd = m.command
        p = [m.param1, m.param2, m.param3, m.param4]
        if cmd == C.MAV_CMD_COMPONENT_ARM_DISARM:
            return self.arm(p[0] >= 0.5)
        if cmd == C.MAV_CMD_DO_SET_MODE:
            if not (int(p[0]) & C.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
                return C.MAV_RESULT_UNSUPPORTED
            return C.MAV_RESULT_ACCEPTED if self.set_mode(int(p[1])) else C.MAV_RESULT_FAILED
        if cmd == C.MAV_CMD_MISSION_START:
            if p[0] != 0 or p[1] != 0:
                return C.MAV_RESULT_DENIED
            if self.mode == AUTO:
                return C.MAV_RESULT_ACCEPTED  # ArduPlane: accepted, does nothing
            return C.MAV_RESULT_ACCEPTED if self.set_mode(AUTO) else C.MAV_RESULT_FAILED
        if cmd == C.MAV_CMD_DO_SET_MISSION_CURRENT:
            return C.MAV_RESULT_ACCEPTED if self.set_current(int(p[0])) else C.MAV_RESULT_FAILED
        if cmd == C.MAV_CMD_DO_CHANGE_SPEED:
            return C.MAV_RESULT_ACCEPTED if self.change_speed(p[0], p[1]) else C.MAV_RESULT_FAILED
        if cmd == C.MAV_CMD_REQUEST_MESSAGE:
            mid = int(p[0])
            if mid == 242 and not self.gps_fix:
                return C.MAV_RESULT_FAILED
            return C.MAV_RESULT_ACCEPTED if (mid in DEFAULT_INTERVALS or mid == 148) else C.MAV_RESULT_UNSUPPORTED
        if cmd == C.MAV_CMD_GET_HOME_POSITION:
            return C.MAV_RESULT_ACCEPTED if self.gps_fix else C.MAV_RESULT_FAILED
        if cmd == C.MAV_CMD_SET_MESSAGE_INTERVAL:
            mid, us = int(p[0]), p[1]
            if mid not in DEFAULT_INTERVALS:
                return C.MAV_RESULT_FAILED
            if us < 0:
                self.intervals[mid] = 0
            elif us == 0:
                self.intervals[mid] = DEFAULT_INTERVALS[mid]
            else:
                self.intervals[mid] = us / 1000.0
            self.next_due[mid] = self.sim_t * 1000.0
            return C.MAV_RESULT_ACCEPTED
        if cmd == C.MAV_CMD_DO_REPOSITION and m.get_type() == "COMMAND_INT":
            return self.reposition(m)
        if cmd == C.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return C.MAV_RESULT_ACCEPTED if self.set_mode(RTL) else C.MAV_RESULT_FAILED
        if cmd == C.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return C.MAV_RESULT_ACCEPTED
        return C.MAV_RESULT_UNSUPPORTED

    def reposition(self, m) -> int:
        """DO_REPOSITION (COMMAND_INT, as ArduPlane): loiter at x, y (deg * 1e7), z in the
        command's frame, radius param3 (0: default); switches to GUIDED with flag bit 1."""
        if not (int(m.param2) & C.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE) and self.mode != GUIDED:
            return C.MAV_RESULT_FAILED
        if m.x == 0 and m.y == 0:
            return C.MAV_RESULT_DENIED
        lat, lon = m.x / 1e7, m.y / 1e7
        if m.frame in (C.MAV_FRAME_GLOBAL, C.MAV_FRAME_GLOBAL_INT):
            h = m.z
        else:
            h = self.home[2] + m.z
        e, n, _ = self.origin.geodetic_to_enu(lat, lon, h)
        if self.mode != GUIDED:
            self.set_mode(GUIDED)
        r = abs(m.param3) if m.param3 else self.cfg.loiter_radius
        self.circle = (e, n, h, self._loiter_r(r), not (m.param3 < 0))
        self._event("reposition", target_enu=[round(e, 3), round(n, 3)], alt=round(h, 3))
        return C.MAV_RESULT_ACCEPTED

    def _data_stream(self, m):
        groups = {0: list(DEFAULT_INTERVALS), 2: [1, 24, 42], 6: [33], 10: [30], 11: [74]}
        ids = groups.get(m.req_stream_id, [])
        for mid in ids:
            if mid == 0:
                continue
            if not m.start_stop or m.req_message_rate == 0:
                self.intervals[mid] = 0
            else:
                self.intervals[mid] = 1000.0 / m.req_message_rate
            self.next_due[mid] = self.sim_t * 1000.0

    # -- parameters (a few read-only-ish ArduPlane names) ---------------------------------------
    def _params(self):
        if self.ap:  # the flight model's own parameters, by their ArduPlane names
            ap = self.cfg.ap
            return {**{n: getattr(ap, n) for n in ApParams.names()}, "MAV_SYSID": float(self.cfg.sysid)}
        lim = self.ac.limits
        return {
            "AIRSPEED_CRUISE": self.ac.airspeed_cmd,
            "AIRSPEED_MIN": lim.min_airspeed,
            "AIRSPEED_MAX": lim.max_airspeed,
            "ROLL_LIMIT_DEG": math.degrees(lim.bank_max),
            "WP_RADIUS": self.cfg.wp_radius,
            "WP_LOITER_RAD": self.cfg.loiter_radius,
            "MAV_SYSID": float(self.cfg.sysid),
        }

    def _param_value(self, name, idx, params):
        return C.MAVLink_param_value_message(name.encode(), float(params[name]), C.MAV_PARAM_TYPE_REAL32,
                                             len(params), idx)

    def _param(self, m):
        if getattr(m, "target_system", 0) not in (0, self.cfg.sysid):
            return
        params = self._params()
        names = list(params)
        t = m.get_type()
        if t == "PARAM_REQUEST_LIST":
            for i, n in enumerate(names):
                self._send(self._param_value(n, i, params))
            return
        pid = m.param_id.decode(errors="ignore") if isinstance(m.param_id, bytes) else str(m.param_id)
        pid = pid.rstrip("\x00")
        if t == "PARAM_REQUEST_READ" and pid not in params and 0 <= m.param_index < len(names):
            pid = names[m.param_index]
        if pid not in params:
            return
        if t == "PARAM_SET" and self.ap and self.cfg.ap.set(pid, m.param_value):
            params = self._params()
        elif t == "PARAM_SET":
            v = float(m.param_value)
            if pid == "AIRSPEED_CRUISE":
                self.change_speed(0, v)
            elif pid == "WP_RADIUS":
                self.cfg.wp_radius = v
            elif pid == "WP_LOITER_RAD":
                self.cfg.loiter_radius = v
            elif pid == "ROLL_LIMIT_DEG" and 0 < v < 89:
                self.ac.limits.load_factor = 1.0 / math.cos(math.radians(v))
            params = self._params()
        self._send(self._param_value(pid, names.index(pid), params))
