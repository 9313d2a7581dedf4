"""The stub aircraft: ArduPlane 4.5.6's modes, commands, mission execution and telemetry on
the MAVLink side, flown by ArduPlane's own guidance and control on its SITL airframe
(apmodel.py, guidance "ap", the default) or by the paper's point mass (model.py, "paper3d").

Sans-IO: `handle(msg, wall_ms)` consumes a decoded message, `tick(wall_ms)` runs protocol
timers, `step(dt)` advances simulated time (physics, mission, telemetry); whatever is to be
sent accumulates in `outbox` and log events in `events` (both drained by the caller). The
protocol's own timers (mission upload re-requests and timeout) run on the simulated clock,
as ArduPilot's do in SITL.

Mission execution is a port of AP_Mission (Plane-4.5.6): a mission state (stopped,
running, complete), the current NAV command (cached: a new upload does not change the item
being flown) and at most one DO command being run. AUTO entry starts or resumes the
mission (it runs disarmed too; the aircraft only follows it when armed), leaving AUTO stops
it. Advancing runs the DO items up to the next NAV item and starts that one; a DO item
completes (MISSION_ITEM_REACHED) at the next mission update unless the NAV item completes
first; MISSION_ITEM_REACHED has one slot per update, so of several items completing in one
update only the last is reported (ArduPlane loses a waypoint's report when a DO item
follows it). A set-current to a DO item makes the next NAV item current and runs the DO item
when the mission runs; every accepted set-current in AUTO restarts from that item. The end of
the mission switches to RTL.

Flight outside the mission (or before AUTO, or disarmed): it flies straight on, holding the
heading and altitude it had when it entered that state, at cruise airspeed, like an aircraft
handed over in cruise. LOITER/CIRCLE/GUIDED circle the position where the mode was entered, at the height it had
then, clockwise unless WP_LOITER_RAD is negative (CIRCLE: always clockwise); RTL circles home.
POSITION_TARGET_GLOBAL_INT reports where it navigates to (ArduPlane's next_WP_loc): the
loiter point, the current mission item; the last one in the straight modes; none in MANUAL.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from . import geo, handover
from .apmodel import ApAircraft, ApParams, Wind
from .mav import MissionCurrent, mavlink
from .mission import Item, MissionServer
from .model import Aircraft, Limits, State, carrot_on_circle, carrot_on_path3d, carrot_polyline, clamp, wrap_pi

MANUAL, CIRCLE, STABILIZE, FBWA, FBWB, CRUISE, AUTO, RTL, LOITER, GUIDED = 0, 1, 2, 5, 6, 7, 10, 11, 12, 15
MODE_NAMES = {MANUAL: "MANUAL", CIRCLE: "CIRCLE", STABILIZE: "STABILIZE", FBWA: "FBWA", FBWB: "FBWB",
              CRUISE: "CRUISE", AUTO: "AUTO", RTL: "RTL", LOITER: "LOITER", GUIDED: "GUIDED"}
STRAIGHT_MODES = {MANUAL, STABILIZE, FBWA, FBWB, CRUISE}
CIRCLE_MODES = {CIRCLE, LOITER, GUIDED}
# base_mode GUIDED flag (ArduPlane's GCS_MAVLINK_Plane::base_mode())
GUIDED_FLAG_MODES = {AUTO, RTL, LOITER, GUIDED, CIRCLE}

C = mavlink
NAV_WAYPOINT = C.MAV_CMD_NAV_WAYPOINT
NAV_LOITER_UNLIM = C.MAV_CMD_NAV_LOITER_UNLIM
NAV_LOITER_TURNS = C.MAV_CMD_NAV_LOITER_TURNS
NAV_LOITER_TIME = C.MAV_CMD_NAV_LOITER_TIME
NAV_RTL = C.MAV_CMD_NAV_RETURN_TO_LAUNCH
NAV_TAKEOFF = C.MAV_CMD_NAV_TAKEOFF
DO_CHANGE_SPEED = C.MAV_CMD_DO_CHANGE_SPEED
DO_JUMP = C.MAV_CMD_DO_JUMP

# Telemetry streams: message id -> default interval (ms of simulated time). ArduPlane 4.5.6
# streams every group at 1 Hz on a SERIAL1 link (SR1_* defaults); HOME_POSITION is sent when
# home is set and on request, EXTENDED_SYS_STATE only on request (0 = not streamed).
DEFAULT_INTERVALS = {0: 1000, 1: 1000, 24: 1000, 30: 1000, 33: 1000, 42: 1000, 74: 1000, 87: 1000, 242: 0, 245: 0}
# POSITION_TARGET_GLOBAL_INT as ArduPlane 4.5.6 sends it (its next_WP_loc; none in MANUAL)
POSITION_TARGET_TYPE_MASK = 0xFDF8
# Message ids ArduPlane 4.5.6 knows for SET_MESSAGE_INTERVAL / REQUEST_MESSAGE
# (GCS_MAVLINK::mavlink_id_to_ap_message_id); the stub produces DEFAULT_INTERVALS' and 148.
KNOWN_MESSAGE_IDS = {
    0, 30, 31, 33, 242, 49, 1, 125, 152, 62, 42, 74, 36, 65, 35, 27, 26, 116, 129, 29, 137, 143, 24, 127, 124,
    128, 2, 34, 22, 162, 163, 164, 108, 178, 165, 168, 173, 132, 133, 181, 180, 259, 260, 271, 262, 285, 286,
    280, 281, 100, 191, 192, 193, 32, 194, 241, 226, 46, 83, 87, 85, 246, 147, 11020, 195, 245, 148, 225,
    11030, 301,
}
# REQUEST_DATA_STREAM groups (ArduPlane's STREAM_* lists) of the messages the stub sends
DATA_STREAMS = {2: [1, 24, 42], 6: [33], 10: [30], 11: [74]}
# Named ArduPlane parameters: (name, MAV_PARAM_TYPE) in the order PARAM_REQUEST_LIST sends them.
PARAM_TYPES = {"AIRSPEED_CRUISE": C.MAV_PARAM_TYPE_REAL32, "AIRSPEED_MIN": C.MAV_PARAM_TYPE_INT16,
               "AIRSPEED_MAX": C.MAV_PARAM_TYPE_INT16, "ROLL_LIMIT_DEG": C.MAV_PARAM_TYPE_REAL32,
               "TECS_CLMB_MAX": C.MAV_PARAM_TYPE_REAL32, "TECS_SINK_MAX": C.MAV_PARAM_TYPE_REAL32,
               "NAVL1_PERIOD": C.MAV_PARAM_TYPE_REAL32, "WP_RADIUS": C.MAV_PARAM_TYPE_INT16,
               "WP_LOITER_RAD": C.MAV_PARAM_TYPE_INT16, "SYSID_THISMAV": C.MAV_PARAM_TYPE_INT16}
# Guidance "ap" also answers for the other parameters its flight model reads (ArduPlane's types)
AP_PARAM_TYPES = {**{n: C.MAV_PARAM_TYPE_REAL32 for n in ApParams.names()},
                  **{n: C.MAV_PARAM_TYPE_INT16 for n in ("RTL_RADIUS", "GLIDE_SLOPE_MIN")},
                  **{n: C.MAV_PARAM_TYPE_INT8 for n in ("THR_MAX", "THR_MIN", "TRIM_THROTTLE", "THR_SLEWRATE",
                                                         "STALL_PREVENTION")},
                  **PARAM_TYPES}
PARAM_INDEX_NONE = 0xFFFF  # PARAM_VALUE.param_index of a read by name or a set
FORCE_ARM, FORCE_DISARM = 2989.0, 21196.0
# AUTOPILOT_VERSION of ArduPlane 4.5.6 SITL (version 4.5.6 official, git bbf0b066)
AP_VERSION = (4 << 24) | (5 << 16) | (6 << 8) | 255
AP_CAPABILITIES = 62319
AP_GIT_HASH = list(b"bbf0b066")

STOPPED, RUNNING, COMPLETE = "stopped", "running", "complete"


def is_nav(cmd: int) -> bool:
    return cmd < C.MAV_CMD_NAV_LAST or cmd in (213, 42702, 42703)  # + SET_YAW_SPEED, SCRIPT_TIME, ATTITUDE_TIME


def cmd_type(cmd: int) -> str:
    """AP_Mission::Mission_Command::type() for the STATUSTEXT "Mission: N <type>"."""
    return {16: "WP", 20: "RTL", 17: "LoitUnlim", 19: "LoitTime", 92: "GuidedEnable", 18: "LoitTurns",
            31: "LoitAltitude", 213: "SetYawSpd", 112: "CondDelay", 114: "CondDist", 178: "ChangeSpeed",
            179: "SetHome", 183: "SetServo", 181: "SetRelay", 184: "RepeatServo", 182: "RepeatRelay",
            202: "DigiCamCfg", 203: "DigiCamCtrl", 206: "SetCamTrigDst", 201: "SetROI", 194: "SetReverse",
            215: "SetRepeatDist", 222: "GuidedLimits", 22: "Takeoff", 21: "Land", 30: "ContinueAndChangeAlt",
            83: "AltitudeWait", 84: "VTOLTakeoff", 85: "VTOLLand", 210: "InvertedFlight", 207: "FenceEnable",
            212: "AutoTuneEnable", 3000: "VTOLTransition", 223: "EngineControl", 115: "CondYaw",
            189: "LandStart", 93: "Delay", 211: "Gripper", 94: "PayloadPlace", 208: "Parachute", 216: "Sprayer",
            218: "AuxFunction", 205: "MountControl", 42600: "Winch", 217: "Scripting", 177: "Jump",
            601: "JumpToTag", 600: "Tag", 191: "Go Around", 42702: "NavScriptTime", 42703: "NavAttitudeTime",
            193: "PauseContinue", 1000: "GimbalPitchYaw"}.get(cmd, "?")


@dataclass
class Config:
    sysid: int = 1
    compid: int = 1
    uav_id: str = ""
    refuse_modes: tuple = ()  # test aid: mode names this aircraft will not enter
    origin: geo.Origin = field(default_factory=lambda: geo.Origin(-35.363262, 149.165237, 584.0))
    home: tuple[float, float, float] | None = None  # (lat, lon, alt AMSL); default: the origin
    start: tuple[float, float, float] = (0.0, 0.0, 100.0)  # ENU
    heading_deg: float = 0.0
    airspeed: float = 20.0  # AIRSPEED_CRUISE
    limits: Limits = field(default_factory=Limits)
    wind_n: float = 0.0
    wind_e: float = 0.0
    wp_radius: float = 10.0  # WP_RADIUS: NAV_WAYPOINT param2 = 0 uses this
    loiter_radius: float = 60.0  # WP_LOITER_RAD
    navl1_period: float = 15.0  # NAVL1_PERIOD (reported; the L1 guidance reads it)
    rtl_alt: float | None = None  # relative to home; None keeps the current altitude
    gps_delay_s: float = 2.0
    request_int: bool = False
    ardupilot_readback: bool = True
    rerequest_ms: int = 1000  # simulated ms, like ArduPilot's millis() in SITL
    ack_delay_ms: int = 0
    opaque_ids: bool = False  # report a plan CRC as opaque_id (ArduPilot 4.6+); 4.5.6 sends 0
    armed: bool = False
    mode: int = MANUAL
    # until the mission first runs: "straight" on (cruise hand-over), "circle" through the start
    # state (clockwise, --loiter-radius), or "freeze" at the start state (a test aid)
    idle: str = "straight"
    # "cruise": start disarmed in `mode`, flying as `idle` says; "loiter": start as the ArduPlane
    # harness hands a real aircraft over (handover.py): fix, armed, AUTO, flying a clockwise
    # NAV_LOITER_UNLIM through `start` at `heading_deg`, home on the ground below its centre
    handover: str = "cruise"
    # "ap": ArduPlane's own guidance and control (L1, TECS, its SITL airframe; apmodel.py) in
    # every mode, in SITL's flat world (geo.ArduPilotOrigin), parameters from `ap`; "paper3d":
    # the paper's point mass turning toward a 3-D carrot on the waypoint polyline within the
    # inclined-plane bound (no climb/sink limit), with a horizontal pursuit law for loiter,
    # RTL and the idle modes (model.py), parameters from the fields above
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
        if self.ap:  # cfg.airspeed: the start airspeed; the demand is AIRSPEED_CRUISE (cfg.ap)
            wind = Wind(cfg.wind_e, cfg.wind_n, cfg.gust_std, cfg.gust_tau, cfg.wind_seed)
            self.ac = ApAircraft(sx, sy, sz, math.radians(cfg.heading_deg), cfg.airspeed, cfg.ap, wind=wind,
                                 origin_alt=cfg.origin.alt_m, curved=False)
            st = self.ac.state
        else:
            st = State(sx, sy, sz, math.radians(cfg.heading_deg) % (2 * math.pi), cfg.airspeed)
            self.ac = Aircraft(st, cfg.limits, wind_e=cfg.wind_e, wind_n=cfg.wind_n, airspeed_cmd=cfg.airspeed)
        self.server = MissionServer(cfg.sysid, cfg.compid, request_int=cfg.request_int,
                                    ardupilot_readback=cfg.ardupilot_readback, rerequest_ms=cfg.rerequest_ms,
                                    ack_delay_ms=cfg.ack_delay_ms, opaque_ids=cfg.opaque_ids)
        self.server.can_clear = lambda: not (self.armed and self.mstate == RUNNING)
        self.sim_t = t0
        self.t0 = t0
        self.outbox: list = []
        self.events: list[dict] = []
        self.mode = cfg.mode
        self.armed = cfg.armed
        self.intervals = dict(DEFAULT_INTERVALS)
        self.next_due = {k: 0.0 for k in self.intervals}
        self.gps_fix = False
        self.new_airspeed: float | None = None  # DO_CHANGE_SPEED target in AUTO/GUIDED
        self.min_groundspeed = 0.0
        self.params = {"AIRSPEED_CRUISE": float(cfg.airspeed), "AIRSPEED_MIN": float(int(cfg.limits.min_airspeed)),
                       "AIRSPEED_MAX": float(int(cfg.limits.max_airspeed)),
                       "ROLL_LIMIT_DEG": math.degrees(cfg.limits.bank_max),
                       "TECS_CLMB_MAX": float(cfg.limits.max_climb), "TECS_SINK_MAX": float(cfg.limits.max_sink),
                       "NAVL1_PERIOD": float(cfg.navl1_period), "WP_RADIUS": float(int(cfg.wp_radius)),
                       "WP_LOITER_RAD": float(int(cfg.loiter_radius)), "SYSID_THISMAV": float(cfg.sysid)}
        self.param_types = PARAM_TYPES
        if self.ap:  # the flight model's parameters, by their ArduPlane names and types
            self.param_types = AP_PARAM_TYPES
            ap = cfg.ap
            for n in ApParams.names():
                v = float(getattr(ap, n))
                if AP_PARAM_TYPES[n] != C.MAV_PARAM_TYPE_REAL32:
                    v = float(int(v))
                    ap.set(n, v)
                self.params[n] = v
        # flight state
        self.hold_heading = st.heading
        self.hold_h = self.origin.enu_to_geodetic(sx, sy, sz)[2]  # geodetic height to hold
        self.circle: tuple[float, float, float, float, bool] | None = None  # cx, cy, height, r, cw
        self.nav_target = self.home  # POSITION_TARGET_GLOBAL_INT's (lat, lon, alt AMSL)
        # mission execution (AP_Mission): state, current NAV (cached) and DO command
        self.mstate = STOPPED
        self.nav_idx: int | None = None
        self.nav_item = None
        self.nav_loaded = False
        self.do_idx: int | None = None
        self.do_loaded = False
        self.do_all_done = False
        self.cur = 0  # the current NAV index as MISSION_CURRENT reports it (0: none)
        self.flown = False  # the mission has run at least once (ends the idle behaviour)
        self.prev = (sx, sy, sz)
        self.prev2 = None
        self.closest = (math.inf, 0.0)
        self.loiter_since: float | None = None
        self.jump_counts: dict[int, int] = {}
        self.watch: list[list] = []  # [seq, command, (x, y, z), best_d, best_t, best_p, since]
        self._reached_slot: int | None = None  # MISSION_ITEM_REACHED to send after this update
        self._after_ack: list | None = None  # messages a command handler sends after its ACK
        self._seen_change = self.server.changed
        self._enu_cache: dict[int, tuple[float, float, float]] = {}
        self._view_key = None
        self._view: list = []
        self._ap_key = None  # guidance "ap": what the autopilot was last told to fly
        self._event("boot", mode=MODE_NAMES.get(self.mode, str(self.mode)), armed=self.armed,
                    heading_deg=cfg.heading_deg, airspeed=cfg.airspeed)
        if cfg.handover == "loiter":
            self._handover_loiter()
        elif self.mode == AUTO:
            self._m_start_or_resume()  # --mode AUTO: the (empty, so RTL) mission at once
        self._apply_airspeed()

    def _handover_loiter(self):
        """The state sitl/arduplane.py hands an ArduPlane over in (see handover.py)."""
        x, y, z = self.cfg.start
        r = self._loiter_r(handover.LOITER_CMD_M)
        flown = self.ac.loiter_flown_radius(r) if self.ap else r  # ArduPlane flies it wider
        cx, cy = handover.centre((x, y), self.cfg.heading_deg, flown)
        clat, clon, _ = self.origin.enu_to_geodetic(cx, cy, 0.0)
        if self.cfg.home is None:
            self.home = (clat, clon, self.origin.alt_m)
            self.home_enu = self.origin.geodetic_to_enu(*self.home)
        h = self.origin.enu_to_geodetic(x, y, z)[2]
        rel = h - self.home[2]
        lat, lon, alt = self.home
        self.server.items = [
            Item(0, 0, NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, int(round(lat * 1e7)), int(round(lon * 1e7)), alt),
            Item(1, 6, NAV_TAKEOFF, 0, 1, handover.TAKEOFF_PITCH_DEG, 0, 0, 0, 0, 0, handover.takeoff_alt(rel)),
            Item(handover.LOITER_SEQ, 6, NAV_LOITER_UNLIM, 0, 1, 0, 0, handover.LOITER_CMD_M, 0,
                 int(round(clat * 1e7)), int(round(clon * 1e7)), rel),
        ]
        self.server.changed += 1
        self._seen_change = self.server.changed
        self.gps_fix = True
        self.server.set_home(self.home)
        self.armed, self.mode, self.flown = True, AUTO, True
        self.mstate = RUNNING
        self.nav_idx, self.nav_item, self.nav_loaded = handover.LOITER_SEQ, self.server.items[-1], True
        self.do_all_done = True
        self._sync_cur()
        tx, ty, tz = self.item_enu(self.cur)
        self.circle = (tx, ty, self.origin.enu_to_geodetic(tx, ty, tz)[2], r, True)
        self.loiter_since = self.sim_t
        self._event("handover", centre_enu=[round(tx, 3), round(ty, 3)], radius_m=round(r, 3), rel_alt=round(rel, 3))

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
        if self._after_ack is not None:
            self._after_ack.append(msg)  # a command handler's output follows its COMMAND_ACK
        else:
            self.outbox.append(msg)

    def statustext(self, text: str, severity: int = C.MAV_SEVERITY_INFO):
        self._send(C.MAVLink_statustext_message(severity, text.encode()[:50], 0, 0))

    def drain(self) -> list:
        out, self.outbox = self.outbox, []
        return out

    # -- mission geometry ------------------------------------------------------------------
    @property
    def items(self):
        """The stored plan as the mission runs it: the current NAV item is the copy taken when
        it started (AP_Mission caches it), whatever an upload has written since."""
        st = self.server.items
        if self.nav_item is None or self.nav_idx is None:
            return st
        i = self.nav_idx
        if i < len(st) and st[i] is self.nav_item:
            return st
        key = (self.server.changed, id(self.nav_item), i)
        if key != self._view_key:
            v = list(st)
            while len(v) < i:  # storage truncated below the cached item: placeholders before it
                v.append(replace(self.nav_item, seq=len(v), command=DO_JUMP, param1=0, param2=0))
            if i < len(v):
                v[i] = self.nav_item
            else:
                v.append(self.nav_item)
            self._view_key, self._view = key, v
        return self._view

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

    # -- modes and arming --------------------------------------------------------------------
    def set_mode(self, mode: int) -> bool:
        if mode not in MODE_NAMES:
            return False
        if MODE_NAMES[mode] in self.cfg.refuse_modes:
            self._event("mode_refused", mode=MODE_NAMES[mode])
            return False  # as ArduPlane refuses AUTO without a usable mission, say
        if mode == self.mode:
            return True  # e.g. AUTO while in AUTO: accepted, does nothing (ArduPlane)
        if self.mode == AUTO and self.mstate == RUNNING:
            self.mstate = STOPPED  # ModeAuto::_exit
        self.mode = mode
        self.new_airspeed = None  # Mode::enter resets the DO_CHANGE_SPEED target
        s = self.ac.state
        if mode in STRAIGHT_MODES:
            self._hold_here()
        elif mode in CIRCLE_MODES:
            # ArduPlane's update_loiter: the sign of WP_LOITER_RAD is the direction (CIRCLE
            # mode banks right whatever it is)
            cw = mode == CIRCLE or self.loiter_radius >= 0
            self.circle = (s.x, s.y, self.pos_geodetic()[2], self._loiter_r(self.loiter_radius), cw)
        elif mode == RTL:
            self._set_rtl_circle()
        self._event("mode", mode=MODE_NAMES[mode])
        if mode == AUTO:
            self._from_here()
            self._m_start_or_resume()
        elif not self.auto_active:
            self._hold_here()
        self._apply_airspeed()
        return True

    @property
    def auto_active(self) -> bool:
        return self.mode == AUTO and self.mstate == RUNNING

    @property
    def flying(self) -> bool:
        """ArduPlane's is_flying(): disarmed it needs airspeed and GPS-confirmed movement;
        the stub always moves through the air, so: once it has a fix."""
        return self.gps_fix

    def _apply_airspeed(self):
        """ArduPlane's target airspeed: a DO_CHANGE_SPEED target in AUTO/GUIDED, else cruise."""
        v = self.new_airspeed if (self.new_airspeed and self.mode in (AUTO, GUIDED)) else self.params["AIRSPEED_CRUISE"]
        if self.ac.airspeed_cmd != v:
            self.ac.airspeed_cmd = v
            self._event("speed", airspeed_cmd=v, speed_type=0)

    def arm_command(self, p1: float, p2: float) -> int:
        """MAV_CMD_COMPONENT_ARM_DISARM as GCS_MAVLINK::handle_command_component_arm_disarm."""
        if p1 == 1.0:
            if self.armed:
                return C.MAV_RESULT_ACCEPTED
            if not self.gps_fix and p2 != FORCE_ARM:
                self.statustext("Arm: AHRS: waiting for home", C.MAV_SEVERITY_CRITICAL)
                return C.MAV_RESULT_FAILED
            self.arm(True)
            return C.MAV_RESULT_ACCEPTED
        if p1 == 0.0:
            if not self.armed:
                return C.MAV_RESULT_ACCEPTED
            if self.flying and p2 != FORCE_DISARM:
                return C.MAV_RESULT_FAILED  # no disarm while flying unless forced
            self.arm(False)
            return C.MAV_RESULT_ACCEPTED
        return C.MAV_RESULT_UNSUPPORTED

    def arm(self, on: bool) -> int:
        """Arm or disarm without checks (the command path is arm_command)."""
        if on and not self.gps_fix:
            return C.MAV_RESULT_FAILED
        if self.armed != on:
            self.armed = on
            self._event("armed" if on else "disarmed")
            self.statustext("Throttle armed" if on else "Throttle disarmed")
            if not on:
                self.new_airspeed = None
                if self.mode != AUTO:
                    self._m_reset()  # AP_Arming_Plane::disarm: reset the mission unless in AUTO
                self._hold_here()
                self._apply_airspeed()
        return C.MAV_RESULT_ACCEPTED

    def _from_here(self):
        """The next leg starts where the aircraft is (start, restart, set-current)."""
        if self.ap:  # ArduPlane: no cross-track on the first leg after a mode change or set-current
            self.ac.reset_crosstrack()
        s = self.ac.state
        self.prev = (s.x, s.y, s.z)
        self.prev2 = None  # the point before prev (3-D carrot polyline), if a waypoint

    # -- mission execution: AP_Mission ---------------------------------------------------------
    def _sync_cur(self):
        self.cur = self.nav_idx if self.nav_idx is not None else 0
        self.server.current = self.nav_idx if self.nav_idx is not None else 0xFFFF

    def _m_reset(self):
        self.nav_loaded = self.do_loaded = self.do_all_done = False
        self.nav_idx = self.do_idx = None
        self.nav_item = None
        self.jump_counts.clear()
        self._sync_cur()

    def _m_start(self):
        self.mstate = RUNNING
        self._m_reset()
        if not self._m_advance(0):
            self._m_complete()

    def _m_start_or_resume(self):
        """MIS_RESTART = 0: resume."""
        if self.mstate == COMPLETE:
            self._m_start()
            return
        if self.mstate == STOPPED:
            self.mstate = RUNNING
            if self.nav_idx is None:
                self._m_start()
                return
        if self.nav_idx >= len(self.server.items):
            self._m_start()  # the cached command is not in the plan any more
            return
        self.nav_item = self.server.items[self.nav_idx]  # cache coherence on resume
        if self.do_loaded and self.do_idx is not None:
            self._m_set_current(self.do_idx)
        elif self.nav_loaded:
            self._m_set_current(self.nav_idx)

    def _next_cmd(self, start: int, count_jumps: bool):
        """AP_Mission::get_next_cmd: the first non-jump item from `start` (jumps followed while
        they have repeats left); (index, item) or None."""
        items = self.server.items
        j = start
        loops = 64
        first_jump = None
        while j < len(items):
            it = items[j]
            if it.command != DO_JUMP:
                return j, it
            loops -= 1
            target, times = int(it.param1), int(it.param2)
            if loops == 0 or target >= len(items) or target == 0:
                return None
            if not count_jumps and first_jump == j:
                return None
            if first_jump is None:
                first_jump = j
            done = self.jump_counts.get(j, 0)
            if times == -1 or done < times:
                if count_jumps:
                    self.jump_counts[j] = done + 1
                j = target
            else:
                j += 1
        return None

    def _m_advance(self, start: int) -> bool:
        """AP_Mission::advance_current_nav_cmd: run the DO items up to the next NAV item from
        `start` (0: after the current one) and start it."""
        if self.mstate != RUNNING or self.nav_loaded:
            return False
        self.do_idx, self.do_loaded, self.do_all_done = None, False, False
        j = start if start > 0 else (1 if self.nav_idx is None else self.nav_idx + 1)
        loops = 255
        while not self.nav_loaded and loops > 0:
            loops -= 1
            r = self._next_cmd(j, True)
            if r is None:
                return False
            j, it = r
            if is_nav(it.command):
                self.nav_idx, self.nav_item, self.nav_loaded = j, it, True
                self._sync_cur()
                self._start_command(j, it)
            elif not self.do_loaded:
                self.do_idx, self.do_loaded = j, True
                self._start_command(j, it)
            j += 1
        if loops == 0:
            return False
        if not self.do_loaded:
            self.do_all_done = True
        return True

    def _m_set_current(self, index: int) -> bool:
        """AP_Mission::set_current_cmd."""
        n = len(self.server.items)
        if index >= n or n == 1:
            return False
        self.do_idx, self.do_loaded, self.do_all_done = None, False, False
        self.nav_loaded = False
        if index == 0 or self.mstate == COMPLETE:
            self.jump_counts.clear()
            index = max(index, 1)
        if self.mstate != RUNNING:
            j = index
            while not self.nav_loaded:
                r = self._next_cmd(j, True)
                if r is None:
                    self.nav_idx = None
                    self._sync_cur()
                    return False
                j, it = r
                if is_nav(it.command):
                    self.nav_idx, self.nav_item, self.nav_loaded = j, it, True
                elif not self.do_loaded:
                    self.do_idx, self.do_loaded = j, True
                j += 1
            if not self.do_loaded:
                self.do_all_done = True
            self.mstate = STOPPED
            self._sync_cur()
            return True
        if not self._m_advance(index):
            self._m_complete()
            return False
        return True

    def _m_advance_do(self):
        """AP_Mission::advance_current_do_cmd: the next DO item before the next NAV item."""
        if self.mstate != RUNNING or self.do_all_done:
            return
        j = 1 if self.do_idx is None else self.do_idx + 1
        r = self._next_cmd(j, False) if j < len(self.server.items) else None
        if r is None or is_nav(r[1].command):
            self.do_all_done = True
            return
        self.do_idx, self.do_loaded = r[0], True
        self._start_command(*r)

    def _m_update_do(self):
        """The DO half of AP_Mission::update() (after the NAV half, which the flight code
        runs: _reached + _goto)."""
        if self.mstate != RUNNING:
            return
        if not self.do_loaded:
            self._m_advance_do()
        elif self.mode == AUTO:  # verify_command_callback: only in AUTO
            self.do_loaded = False  # DO commands the stub runs complete at once
            self._verified(self.do_idx, self.server.items[self.do_idx] if self.do_idx < len(self.server.items)
                           else None, 0.0)

    def _m_complete(self):
        self.mstate = COMPLETE
        self._event("mission_complete")
        if self.mode == AUTO:  # exit_mission_callback
            self.set_mode(RTL)
            self.statustext("Mission complete, changing mode to RTL")

    def _start_command(self, seq: int, it):
        """AP_Mission::start_command + Plane::start_command_callback (effects only in AUTO)."""
        if it.command == DO_JUMP:
            self.statustext(f"Mission: {seq} {cmd_type(it.command)} {int(it.param1)}")
        else:
            self.statustext(f"Mission: {seq} {cmd_type(it.command)}")
        if self.mode != AUTO:
            return
        if is_nav(it.command):
            self.flown = True
            self.closest = (math.inf, self.sim_t)
            self.loiter_since = None
            self.circle = None
            self._enu_cache.pop(seq, None)
            self._event("nav_start", seq=seq, command=it.command, target_enu=[round(v, 3) for v in self.item_enu(seq)])
            if it.command == NAV_RTL:
                self.set_mode(RTL)
            elif self.ap and self.armed:
                self._ap_begin(seq, it)  # Plane::set_next_WP and friends
        elif it.command == DO_CHANGE_SPEED:
            self.change_speed(it.param1, it.param2, it.param3)

    def _goto(self, seq: int):
        """The flight code's NAV item completed (after _reached): advance from `seq`."""
        self.nav_loaded = False
        if not self._m_advance(seq):
            self._m_complete()

    def change_speed(self, speed_type: float, speed: float, throttle: float = -1.0) -> bool:
        """Plane::do_change_speed: airspeed within AIRSPEED_MIN..MAX (inclusive) or -2 (back to
        cruise); groundspeed sets the minimum ground speed; else a throttle in (0, 100]."""
        st = int(speed_type)
        if st == 0:
            if speed == -2.0:
                self.new_airspeed = None
                self._apply_airspeed()
                return True
            if self.params["AIRSPEED_MIN"] <= speed <= self.params["AIRSPEED_MAX"]:
                self.new_airspeed = float(speed)
                self.statustext(f"Set airspeed {int(speed)} m/s")
                self._apply_airspeed()
                return True
        elif st == 1:
            self.statustext(f"Set groundspeed {int(speed)}")
            self.min_groundspeed = float(speed)
            return True
        if 0 < throttle <= 100:
            self.statustext(f"Set throttle {int(throttle)}")
            return True
        return False

    def _reached(self, seq: int, dist: float, **kw):
        """The flight code's NAV item `seq` completed (Plane::verify_command true)."""
        it = self.items[seq] if seq < len(self.items) else None
        if it is not None and it.command == NAV_WAYPOINT:
            how = "Passed" if kw.get("by") == "plane" else "Reached"
            self.statustext(f"{how} waypoint #{seq} dist {int(dist)}m")
        self._verified(seq, it, dist, **kw)

    def _verified(self, seq: int, it, dist: float, **kw):
        """verify_command_callback: MISSION_ITEM_REACHED (one slot per update) and the log."""
        self._reached_slot = seq
        self._event("item_reached", seq=seq, command=None if it is None else it.command, dist_m=round(dist, 3), **kw)

    def _flush_reached(self):
        if self._reached_slot is not None:
            self._send(C.MAVLink_mission_item_reached_message(self._reached_slot))
            self._reached_slot = None

    def _send_current(self, seq: int | None = None):
        msg = self.make_message(42)
        if seq is not None:
            msg.seq = seq
        self._send(msg)

    def set_current(self, seq: int, reset: bool = False) -> int:
        """DO_SET_MISSION_CURRENT (GCS_MAVLINK::handle_command_do_set_mission_current)."""
        if not (0 <= seq < len(self.server.items)):
            return C.MAV_RESULT_DENIED
        if reset:
            self._m_reset()
        if self.mstate == RUNNING:
            self._from_here()
        if not self._m_set_current(seq):
            return C.MAV_RESULT_FAILED
        if reset:
            self._m_start_or_resume()
        self._event("set_current", seq=seq)
        self._send_current()  # volunteered after the ACK
        return C.MAV_RESULT_ACCEPTED

    def _mission_changed(self):
        keep = self._enu_cache.get(self.nav_idx) if self.nav_idx is not None else None
        self._enu_cache.clear()
        if keep is not None and self.nav_item is not None:
            self._enu_cache[self.nav_idx] = keep  # the cached NAV item keeps its target
        self._event("mission_changed", count=len(self.server.items), opaque_id=self.server.opaque_id)

    def _takeoff_step(self):
        """NAV_TAKEOFF in flight: climb straight ahead to its altitude; complete above it
        (Plane::verify_takeoff)."""
        it = self.items[self.cur]
        target = self.home[2] + it.z if it.frame in (3, 6, 10, 11) else it.z
        rel = self.pos_geodetic()[2] - self.home[2]
        if self.pos_geodetic()[2] > target:
            self.statustext(f"Takeoff complete at {rel:.2f}m")
            self._verified(self.cur, it, 0.0)
            self._from_here()
            self._goto(self.cur + 1)
            return
        self.ac.hold_heading(self.hold_heading)
        self.ac.hold_altitude(self._z_for_height(target + 1.0))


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
        r = self._next_cmd(seq + 1, False)
        j = seq + 1
        while r is not None and not is_nav(r[1].command):
            j = r[0] + 1
            r = self._next_cmd(j, False)
        if r is None or (r[1].x == 0 and r[1].y == 0):
            return None
        p = self.item_enu(r[0])
        return p[0], p[1]

    def _ap_target(self, seq: int):
        """(x, y, height above the origin's altitude): ArduPlane holds altitudes, not ENU z."""
        x, y, z = self.item_enu(seq)
        return x, y, self.origin.enu_to_geodetic(x, y, z)[2] - self.origin.alt_m

    def _ap_begin(self, seq: int, it):
        """ArduPlane's start of a NAV item (set_next_WP and friends)."""
        ac = self.ac
        cmd = it.command
        if cmd in (NAV_LOITER_UNLIM, NAV_LOITER_TIME, NAV_LOITER_TURNS):
            # radii as AP_Mission stores them: whole metres, above 255 m in tens (turns)
            r = abs(it.param3)
            r = 0.0 if cmd == NAV_LOITER_TIME else (float(int(r)) if r <= 255 or cmd != NAV_LOITER_TURNS else 10.0 * int(r / 10))
            goal = {NAV_LOITER_TIME: "time", NAV_LOITER_TURNS: "turns"}.get(cmd, "unlim")
            ac.begin_loiter(self._ap_target(seq), r, -1 if it.param3 < 0 else 1, seq=seq, goal=goal,
                            turns=max(it.param1, 0.0), time_s=max(it.param1, 0.0), xtrack_exit=it.param4 > 0,
                            following=self._next_nav_point(seq))
        elif cmd == NAV_TAKEOFF:
            target = self.home[2] + it.z if it.frame in (3, 6, 10, 11) else it.z
            ac.begin_heading(self.hold_heading, target + 1.0 - self.origin.alt_m)
        else:
            wp = cmd == NAV_WAYPOINT
            ac.begin_waypoint(self._ap_target(seq), accept=it.param2 if wp else 0.0, passby=it.param3 if wp else 0.0,
                              following=self._next_nav_point(seq), seq=seq)
        self._ap_key = ("item", seq, id(it))

    def _ap_circle(self):
        """Loiter about self.circle (LOITER/CIRCLE/GUIDED/RTL modes, the idle circle)."""
        if self._ap_key == ("circle", self.circle):
            return
        cx, cy, h, r, cw = self.circle[:5]
        self.ac.begin_loiter((cx, cy, h - self.origin.alt_m), r, 1 if cw else -1, from_here=True)
        self._ap_key = ("circle", self.circle)

    def _ap_hold(self):
        key = ("hold", self.hold_heading, self.hold_h)
        if self._ap_key != key:
            self.ac.begin_heading(self.hold_heading, self.hold_h - self.origin.alt_m)
            self._ap_key = key

    def _ap_step(self, dt: float):
        ac, s = self.ac, self.ac.state
        if self.mode == AUTO and self.mstate != RUNNING:
            self.set_mode(RTL)  # ModeAuto::update without a running mission
            self.statustext("Aircraft in auto without a running mission")
        following = self.auto_active and self.armed and self.nav_loaded and self.cur < len(self.items)
        if following:
            it = self.items[self.cur]
            if self._ap_key != ("item", self.cur, id(it)):
                self._ap_begin(self.cur, it)
        elif self.mode in CIRCLE_MODES or self.mode == RTL:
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
        if following:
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
        if it.command == NAV_TAKEOFF:  # Plane::verify_takeoff: above its altitude
            target = self.home[2] + it.z if it.frame in (3, 6, 10, 11) else it.z
            if self.pos_geodetic()[2] > target:
                self.statustext(f"Takeoff complete at {self.pos_geodetic()[2] - self.home[2]:.2f}m")
                self._verified(self.cur, it, 0.0)
                self._from_here()
                self._goto(self.cur + 1)
            return
        leg = self.ac.leg
        if leg is not None and leg.kind == "loiter":
            if self.loiter_since is None and leg.started_loiter:
                self.loiter_since = self.sim_t
                self._event("loiter_enter", seq=self.cur, radius_m=round(leg.radius * self.ac.ap_e2t() ** 2, 3))
            if done is not None:
                self.prev, self.prev2 = (s.x, s.y, s.z), None
                self.statustext("Loiter time complete" if it.command == NAV_LOITER_TIME else "Loiter orbits complete")
                self._reached(self.cur, done[1])
                self._goto(self.cur + 1)
            return
        if done is not None:
            how, dist = done
            self._reached(self.cur, dist, closest_m=round(self.closest[0], 3),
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
        if self.mode == AUTO and self.mstate != RUNNING:
            self.set_mode(RTL)  # ModeAuto::update without a running mission
            self.statustext("Aircraft in auto without a running mission")
        following = self.auto_active and self.armed and self.nav_loaded and self.cur < len(self.items)
        if following and self.items[self.cur].command == NAV_TAKEOFF:
            self._takeoff_step()
        elif following:
            self._nav_step()
        elif self.mode in CIRCLE_MODES or self.mode == RTL:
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
                r = self._loiter_r(self.loiter_radius)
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
        if self.mode == AUTO:
            self._m_update_do()
        self._flush_reached()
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

    def base_mode(self) -> int:
        """GCS_MAVLINK_Plane::base_mode(): no AUTO flag in any mode; STABILIZE and (stick
        mixing on by default) MANUAL_INPUT in every mode; GUIDED in the navigating modes."""
        base = C.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | C.MAV_MODE_FLAG_STABILIZE_ENABLED
        base |= C.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.mode in GUIDED_FLAG_MODES:
            base |= C.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            base |= C.MAV_MODE_FLAG_SAFETY_ARMED
        return base

    def mission_state_code(self) -> int:
        if len(self.server.items) < 2:
            return C.MISSION_STATE_NO_MISSION
        return {STOPPED: C.MISSION_STATE_NOT_STARTED, RUNNING: C.MISSION_STATE_ACTIVE,
                COMPLETE: C.MISSION_STATE_COMPLETE}[self.mstate]

    def make_message(self, mid: int):
        s, ac = self.ac.state, self.ac
        ms = self.sim_ms
        if mid == 0:
            status = C.MAV_STATE_ACTIVE if self.flying else C.MAV_STATE_STANDBY
            return C.MAVLink_heartbeat_message(C.MAV_TYPE_FIXED_WING, C.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                               self.base_mode(), self.mode, status, 3)
        if mid == 42:
            # ArduPlane 4.5.6 sends MISSION_CURRENT without the mission_id extension (reads as 0)
            return MissionCurrent(self.cur, max(len(self.server.items) - 1, 0), self.mission_state_code(),
                                  1 if self.mode == AUTO else 0, self.server.wire_opaque_id, 0, 0)
        if mid == 245:
            landed = C.MAV_LANDED_STATE_IN_AIR if self.flying else C.MAV_LANDED_STATE_ON_GROUND
            return C.MAVLink_extended_sys_state_message(C.MAV_VTOL_STATE_UNDEFINED, landed)
        if mid == 242:
            return self.home_position() if self.gps_fix else None
        if mid == 148:
            return self.autopilot_version()
        if mid == 87:
            if self.mode == MANUAL:
                return None
            lat, lon, alt = self._nav_target()
            return C.MAVLink_position_target_global_int_message(
                ms, C.MAV_FRAME_GLOBAL, POSITION_TARGET_TYPE_MASK, int(round(lat * 1e7)), int(round(lon * 1e7)), alt,
                0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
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
        return None

    def _nav_target(self) -> tuple[float, float, float]:
        """ArduPlane's next_WP_loc (lat, lon, alt AMSL): the current NAV item in AUTO, the
        circle's centre in the loiter modes and RTL; otherwise the last one."""
        if self.auto_active and self.nav_loaded and self.cur < len(self.items):
            it = self.items[self.cur]
            if it.x != 0 or it.y != 0:
                x, y, z = self.item_enu(self.cur)
                self.nav_target = self.origin.enu_to_geodetic(x, y, z)
        elif (self.mode in CIRCLE_MODES or self.mode == RTL) and self.circle is not None:
            cx, cy, h = self.circle[:3]
            lat, lon, _ = self.origin.enu_to_geodetic(cx, cy, 0.0)
            self.nav_target = (lat, lon, h)
        return self.nav_target

    def autopilot_version(self):
        return C.MAVLink_autopilot_version_message(AP_CAPABILITIES, AP_VERSION, 0, 0, 0, AP_GIT_HASH, [0] * 8, [0] * 8,
                                                   0, 0, 0, [0] * 18)

    def home_position(self):
        lat, lon, alt = self.home
        return C.MAVLink_home_position_message(
            int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
            # local position of home in MAVLink's NED local frame about the mission origin
            self.home_enu[1], self.home_enu[0], -self.home_enu[2], [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
            self.sim_ms * 1000)

    # -- inbound ---------------------------------------------------------------------------------
    def tick(self, wall_ms: int):
        """Protocol timers; they run on the simulated clock (`wall_ms` is not used)."""
        for m in self.server.tick(self.sim_ms):
            self._send(m)

    def handle(self, m, wall_ms: int):
        t = m.get_type()
        if t.startswith("MISSION_") and t not in ("MISSION_SET_CURRENT", "MISSION_ACK"):
            for out in self.server.handle(m, self.sim_ms):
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
            # no ACK; ArduPlane echoes the requested seq in one MISSION_CURRENT (even a DO item's)
            if self.mstate == RUNNING:
                self._from_here()
            if self._m_set_current(m.seq):
                self._event("set_current", seq=m.seq)
                self._send_current(m.seq)
        elif t in ("COMMAND_LONG", "COMMAND_INT"):
            if tc not in (0, self.cfg.compid):
                return
            self._after_ack = []
            try:
                res = self.command(m)
            finally:
                after, self._after_ack = self._after_ack, None
            self._send(C.MAVLink_command_ack_message(m.command, res, 0, 0, m.get_srcSystem(), m.get_srcComponent()))
            for out in after:
                self._send(out)
        elif t == "SET_MODE":
            if m.base_mode & C.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                res = C.MAV_RESULT_ACCEPTED if self.set_mode(m.custom_mode) else C.MAV_RESULT_FAILED
            else:
                res = C.MAV_RESULT_DENIED
            # ArduPilot ACKs the SET_MODE message with a COMMAND_ACK for "command" 11
            self._send(C.MAVLink_command_ack_message(C.MAVLINK_MSG_ID_SET_MODE, res, 0, 0, m.get_srcSystem(),
                                                     m.get_srcComponent()))
        elif t == "REQUEST_DATA_STREAM":
            self._data_stream(m)
        elif t in ("PARAM_REQUEST_READ", "PARAM_REQUEST_LIST", "PARAM_SET"):
            self._param(m)

    def command(self, m) -> int:
        cmd = m.command
        p = [m.param1, m.param2, m.param3, m.param4]
        if cmd == C.MAV_CMD_COMPONENT_ARM_DISARM:
            return self.arm_command(p[0], p[1])
        if cmd == C.MAV_CMD_DO_SET_MODE:
            if not (int(p[0]) & C.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
                return C.MAV_RESULT_DENIED
            return C.MAV_RESULT_ACCEPTED if self.set_mode(int(p[1])) else C.MAV_RESULT_FAILED
        if cmd == C.MAV_CMD_MISSION_START:
            self.set_mode(AUTO)  # ArduPlane: no check of first/last items; AUTO in AUTO does nothing
            return C.MAV_RESULT_ACCEPTED
        if cmd == C.MAV_CMD_DO_SET_MISSION_CURRENT:
            return self.set_current(int(p[0]), reset=p[1] == 1.0)
        if cmd == C.MAV_CMD_DO_CHANGE_SPEED:
            if self.mode not in (AUTO, GUIDED):
                return C.MAV_RESULT_FAILED
            return C.MAV_RESULT_ACCEPTED if self.change_speed(p[0], p[1], p[2]) else C.MAV_RESULT_FAILED
        if cmd == C.MAV_CMD_REQUEST_MESSAGE:
            mid = int(p[0])
            if mid not in KNOWN_MESSAGE_IDS:
                return C.MAV_RESULT_FAILED
            msg = self.make_message(mid)
            if msg is not None:
                self._send(msg)
            return C.MAV_RESULT_ACCEPTED
        if cmd == C.MAV_CMD_GET_HOME_POSITION:
            if not self.gps_fix:
                return C.MAV_RESULT_FAILED
            self._send(self.home_position())
            return C.MAV_RESULT_ACCEPTED
        if cmd == C.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(int(p[0]), int(p[1]))
        if cmd == C.MAV_CMD_GET_MESSAGE_INTERVAL:
            return self._get_interval(int(p[0]))
        if cmd == C.MAV_CMD_DO_REPOSITION and m.get_type() == "COMMAND_INT":
            return self.reposition(m)
        if cmd == C.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            self.set_mode(RTL)
            return C.MAV_RESULT_ACCEPTED
        if cmd == C.MAV_CMD_NAV_LOITER_UNLIM:
            self.set_mode(LOITER)
            return C.MAV_RESULT_ACCEPTED
        if cmd == C.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._send(self.autopilot_version())
            return C.MAV_RESULT_ACCEPTED
        return C.MAV_RESULT_UNSUPPORTED

    def _set_interval(self, mid: int, us: int) -> int:
        """GCS_MAVLINK::set_message_interval: 0 = default, -1 = off, sub-ms = 1 ms, at most 60 s."""
        if mid not in KNOWN_MESSAGE_IDS:
            self.statustext(f"No ap_message for mavlink id ({mid})")
            return C.MAV_RESULT_DENIED
        if us == 0:
            ms = DEFAULT_INTERVALS.get(mid, 0)
        elif us == -1:
            ms = 0
        elif us < 1000:
            ms = 1
        elif us > 60_000_000:
            ms = 60_000
        else:
            ms = us // 1000
        if mid in DEFAULT_INTERVALS:  # a message the stub can stream
            self.intervals[mid] = ms
            self.next_due[mid] = self.sim_t * 1000.0
        return C.MAV_RESULT_ACCEPTED

    def _get_interval(self, mid: int) -> int:
        """GCS_MAVLINK::handle_command_get_message_interval: MESSAGE_INTERVAL before the ACK."""
        if mid >= 1 << 16 or mid not in KNOWN_MESSAGE_IDS:
            self.outbox.append(C.MAVLink_message_interval_message(mid, 0))
            return C.MAV_RESULT_FAILED
        ms = self.intervals.get(mid, 0)
        self.outbox.append(C.MAVLink_message_interval_message(mid, ms * 1000 if ms > 0 else -1))
        return C.MAV_RESULT_ACCEPTED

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
        r = abs(m.param3) if m.param3 else self.loiter_radius
        cw = m.param3 > 0 or (m.param3 == 0 and self.loiter_radius >= 0)  # 0: WP_LOITER_RAD's sign
        self.circle = (e, n, h, self._loiter_r(r), cw)
        self._event("reposition", target_enu=[round(e, 3), round(n, 3)], alt=round(h, 3))
        return C.MAV_RESULT_ACCEPTED

    def _data_stream(self, m):
        if getattr(m, "target_system", 0) not in (0, self.cfg.sysid):
            return
        groups = dict(DATA_STREAMS)
        groups[0] = [mid for ids in DATA_STREAMS.values() for mid in ids]
        for mid in groups.get(m.req_stream_id, []):
            if not m.start_stop or m.req_message_rate == 0:
                self.intervals[mid] = 0
            else:
                self.intervals[mid] = 1000.0 / m.req_message_rate
            self.next_due[mid] = self.sim_t * 1000.0

    # -- parameters (the ArduPlane 4.5.6 names a GCS reads) ----------------------------------------
    def _param_value(self, name: str, index: int):
        return C.MAVLink_param_value_message(name.encode(), float(self.params[name]), self.param_types[name],
                                             len(self.params), index)

    def set_param(self, name: str, value: float) -> None:
        """Store a parameter as ArduPilot does (integers truncated) and apply it."""
        if self.param_types[name] != C.MAV_PARAM_TYPE_REAL32:
            value = float(int(max(-32768.0, min(32767.0, value))))
        self.params[name] = value
        if self.ap:  # the flight model reads its parameters (and these cfg copies) at once
            self.cfg.ap.set(name, value)
            if name == "AIRSPEED_CRUISE":
                self.cfg.airspeed = value
                self._apply_airspeed()
            elif name in ("NAVL1_PERIOD", "WP_RADIUS", "WP_LOITER_RAD"):
                setattr(self.cfg, {"NAVL1_PERIOD": "navl1_period", "WP_RADIUS": "wp_radius",
                                   "WP_LOITER_RAD": "loiter_radius"}[name], value)
            return
        lim = self.ac.limits
        if name == "AIRSPEED_CRUISE":
            self.cfg.airspeed = value
            self._apply_airspeed()
        elif name == "AIRSPEED_MIN":
            lim.min_airspeed = value
        elif name == "AIRSPEED_MAX":
            lim.max_airspeed = value
        elif name == "ROLL_LIMIT_DEG" and 0 < value < 89:
            lim.load_factor = 1.0 / math.cos(math.radians(value))
        elif name == "TECS_CLMB_MAX":
            lim.max_climb = value
        elif name == "TECS_SINK_MAX":
            lim.max_sink = value
        elif name == "NAVL1_PERIOD":
            self.cfg.navl1_period = value
        elif name == "WP_RADIUS":
            self.cfg.wp_radius = value
        elif name == "WP_LOITER_RAD":
            self.cfg.loiter_radius = value

    def _param(self, m):
        if getattr(m, "target_system", 0) not in (0, self.cfg.sysid):
            return
        names = list(self.params)
        t = m.get_type()
        if t == "PARAM_REQUEST_LIST":
            for i, n in enumerate(names):
                self._send(self._param_value(n, i))
            return
        pid = m.param_id.decode(errors="ignore") if isinstance(m.param_id, bytes) else str(m.param_id)
        pid = pid.rstrip("\x00")
        if t == "PARAM_REQUEST_READ":
            if m.param_index != -1:  # by index: the name is ignored
                if 0 <= m.param_index < len(names):
                    self._send(self._param_value(names[m.param_index], m.param_index))
                return
            if pid in self.params:
                self._send(self._param_value(pid, PARAM_INDEX_NONE))
            return
        # PARAM_SET: unknown names and NaN/inf are ignored without a reply
        v = float(m.param_value)
        if pid not in self.params or math.isnan(v) or math.isinf(v):
            return
        self.set_param(pid, v)
        self._send(self._param_value(pid, PARAM_INDEX_NONE))
