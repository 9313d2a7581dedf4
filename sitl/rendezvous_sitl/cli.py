"""`stub.py`: one simulated ArduPlane-like aircraft on a MAVLink 2 link."""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time

from . import geo, scenario
from .link import Faults, Link, open_transport
from .mav import Codec
from .apmodel import ApParams
from .model import Limits
from .vehicle import AUTO, MODE_NAMES, Config, Vehicle


class _Fmt(argparse.ArgumentDefaultsHelpFormatter):
    def _get_help_string(self, action):
        h = action.help or ""
        if "default" in h.lower() or action.default in (None, False, True) or action.default is argparse.SUPPRESS:
            return h
        return h + " (default: %(default)s)"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="stub.py", description=__doc__, formatter_class=_Fmt)
    g = p.add_argument_group("identity and start (a mission file supplies these; flags override)")
    g.add_argument("--mission", metavar="FILE", help="rendezvous mission file (TOML)")
    g.add_argument("--uav", metavar="ID", help="the [[uav]] id to fly from --mission")
    g.add_argument("--sysid", type=int, help="MAVLink system id (default 1)")
    g.add_argument("--origin", nargs=3, type=float, metavar=("LAT", "LON", "ALT"),
                   help="ENU origin (deg, deg, m AMSL); default the mission file's or -35.363262 149.165237 584")
    g.add_argument("--home", nargs=3, type=float, metavar=("LAT", "LON", "ALT"), help="home (default: the origin)")
    g.add_argument("--position", nargs=3, type=float, metavar=("X", "Y", "Z"), help="start, ENU metres from the origin")
    g.add_argument("--heading", type=float, help="initial heading, degrees from north clockwise")
    g.add_argument("--airspeed", type=float, help="cruise airspeed m/s")
    g = p.add_argument_group("airframe and guidance")
    g.add_argument("--guidance", choices=["ap", "paper3d"], default="ap",
                   help="ap = ArduPlane's own AUTO/LOITER/RTL guidance and control on its SITL airframe (L1 "
                        "tracking of each leg with its corner overshoot, flat turns within ROLL_LIMIT_DEG, TECS "
                        "climb/sink limits and speed/height coupling, ArduPlane's waypoint completion; "
                        "parameters by ArduPlane name, see --param); paper3d = the paper's point mass turning "
                        "toward a 3-D carrot on the waypoint polyline at most at the inclined-plane bound (no "
                        "climb/sink limit)")
    g.add_argument("--param", nargs=2, action="append", default=[], metavar=("NAME", "VALUE"),
                   help="ap: set an ArduPlane parameter of the model (repeatable; also settable by PARAM_SET): "
                        + ", ".join(ApParams.names()) + "; defaults are ArduPilot SITL's plane.parm")
    g.add_argument("--load-factor", type=float, help="paper3d: max load factor eta (bank = acos(1/eta)); default file's or 1.414")
    g.add_argument("--min-airspeed", type=float, help="AIRSPEED_MIN: DO_CHANGE_SPEED lower limit (default the file's, else plane.parm's 10)")
    g.add_argument("--max-airspeed", type=float, help="AIRSPEED_MAX: DO_CHANGE_SPEED upper limit (default the file's, else plane.parm's 30)")
    g.add_argument("--max-accel", type=float, default=1.5, help="paper3d: airspeed change limit m/s^2")
    g.add_argument("--max-climb", type=float, help="TECS_CLMB_MAX: climb rate limit m/s (default 5)")
    g.add_argument("--max-sink", type=float, help="TECS_SINK_MAX: sink rate limit m/s (default 5)")
    g.add_argument("--roll-rate", type=float, default=90.0, help="paper3d: roll rate limit deg/s (ap: RLL2SRV_RMAX)")
    g.add_argument("--lookahead-s", type=float, default=0.75, help="paper3d loiter/idle pursuit look-ahead, seconds of ground speed")
    g.add_argument("--lookahead-min", type=float, default=8.0, help="paper3d loiter/idle pursuit minimum look-ahead distance m")
    g.add_argument("--lookahead3d-r", type=float, default=0.3,
                   help="paper3d carrot distance: this fraction of the level turn radius ...")
    g.add_argument("--lookahead3d-s", type=float, default=0.2, help="... plus this many seconds of airspeed (and at least the local waypoint spacing, at most twice the sum)")
    g.add_argument("--wp-radius", type=float, help="WP_RADIUS: acceptance radius when NAV_WAYPOINT param2 is 0 (default ap 50; paper3d file's or 10)")
    g.add_argument("--navl1-period", type=float, help="NAVL1_PERIOD: the L1 period s (default 15; paper3d only reports it)")
    g.add_argument("--loiter-radius", type=float, help="WP_LOITER_RAD: loiter/RTL circle radius m (default ap 80, paper3d 60)")
    g.add_argument("--rtl-alt", type=float, help="RTL altitude above home m (default: ap RTL_ALTITUDE 100, paper3d keep current)")
    g.add_argument("--wind-north", type=float, default=0.0, help="constant wind towards north m/s")
    g.add_argument("--wind-east", type=float, default=0.0, help="constant wind towards east m/s")
    g.add_argument("--gust-std", type=float, default=0.0, metavar="M_S",
                   help="ap: gusts on top of the steady wind, standard deviation per axis (east, north, up), "
                        "a first-order Gauss-Markov process seeded by --seed (ArduPilot SITL's SIM_WIND_TURB is "
                        "this std with a correlation time of 50 physics steps)")
    g.add_argument("--gust-tau", type=float, default=2.0, metavar="S", help="ap: correlation time of the gusts")
    g = p.add_argument_group("autopilot behaviour")
    g.add_argument("--request-int", action="store_true", help="request upload items with MISSION_REQUEST_INT (default: legacy MISSION_REQUEST like ArduPlane)")
    rb = g.add_mutually_exclusive_group()
    rb.add_argument("--ardupilot-readback", dest="ardupilot_readback", action="store_true", default=True,
                    help="download like ArduPlane: frame 6->3, 5->0, item 0 = home (default)")
    rb.add_argument("--exact-readback", dest="ardupilot_readback", action="store_false",
                    help="download items exactly as uploaded")
    g.add_argument("--rerequest-ms", type=int, default=1000,
                   help="re-request an upload item more than this long after the last request (simulated ms, "
                        "like ArduPilot's own clock in SITL; the upload is cancelled after 8000)")
    g.add_argument("--ack-delay-ms", type=int, default=0,
                   help="defer the final upload MISSION_ACK by this long (simulated ms), as ArduPilot 4.6+ does "
                        "(~500) while it computes the plan CRC; 0: at once, like 4.5.6")
    g.add_argument("--opaque-id", action="store_true",
                   help="report a plan CRC as opaque_id / mission_id (ArduPilot 4.6+); default 0, like 4.5.6")
    g.add_argument("--gps-delay", type=float, default=2.0, help="sim seconds until a 3D fix (before: 0,0 positions, no home, no arming)")
    g.add_argument("--idle", choices=["straight", "circle", "freeze"], default="straight",
                   help="until the mission first runs: fly straight on (default, like a plane handed over in "
                        "cruise), circle through the start state (clockwise, --loiter-radius), or freeze at the "
                        "start state (a test aid: the plan's start state is still true when AUTO begins)")
    g.add_argument("--handover", choices=["cruise", "loiter"], default="cruise",
                   help="cruise: start disarmed in --mode, flying as --idle says; loiter: start as sitl/arduplane.py "
                        "hands a real ArduPlane over: GPS fix, armed, AUTO, a clockwise NAV_LOITER_UNLIM (item 2 "
                        "after home and a take-off) through the start position at the start heading, home on the "
                        "ground below its centre")
    g.add_argument("--armed", action="store_true", help="start armed")
    g.add_argument("--mode", default="MANUAL", choices=sorted(MODE_NAMES.values()), help="start mode")
    g.add_argument("--refuse-mode", action="append", default=[], choices=sorted(MODE_NAMES.values()),
                   help="test aid: never enter this mode (a mode change to it fails, as ArduPlane refuses AUTO "
                        "without a usable mission); repeatable")
    g = p.add_argument_group("link")
    g.add_argument("--gcs", default="udp:127.0.0.1:14550",
                   help="udp:HOST:PORT (client, like SITL), udpin:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT, serial:PATH[:BAUD]")
    g.add_argument("--listen", type=int, metavar="PORT", help="shorthand for --gcs udpin:0.0.0.0:PORT")
    g.add_argument("--source-port", type=int, default=0, help="local UDP port of the udp client (0: ephemeral)")
    g.add_argument("--drop", type=float, default=0.0, help="packet loss probability")
    g.add_argument("--dup", type=float, default=0.0, help="packet duplication probability")
    g.add_argument("--delay", type=float, default=0.0, metavar="MS", help="added latency, wall ms")
    g.add_argument("--fault-dir", choices=["both", "in", "out"], default="both", help="which direction faults hit")
    g.add_argument("--seed", type=int, default=None, help="RNG seed for faults")
    g = p.add_argument_group("time and output")
    g.add_argument("--speedup", type=float, default=1.0, help="simulated seconds per wall second")
    g.add_argument("--dt", type=float, default=0.02, help="physics step, sim seconds")
    g.add_argument("--duration", type=float, default=0.0, help="exit after this many sim seconds (0: run until killed)")
    g.add_argument("--sim-epoch", type=float, default=None, metavar="UNIX_TIME",
                   help="start the simulated clock at (now - UNIX_TIME) x speedup instead of 0, so that stubs "
                        "started together share one clock (launch.py passes its start time)")
    g.add_argument("--log", metavar="FILE", help="append JSON-line events here")
    g.add_argument("--log-positions", type=float, default=0.0, metavar="HZ", help="also log 'pos' events at this sim rate")
    g.add_argument("--quiet", action="store_true", help="no start-up line on stderr")
    return p


def build_config(a) -> Config:
    cfg = Config()
    lf, minv, maxv, radius = None, None, None, None
    if a.mission:
        mf = scenario.load(a.mission)
        if not a.uav:
            if len(mf.uavs) != 1:
                raise SystemExit("--uav ID is required with a mission file of several UAVs")
            a.uav = mf.uavs[0].id
        u = mf.uav(a.uav)
        cfg.origin = mf.origin
        cfg.uav_id, cfg.sysid = u.id, u.sysid
        cfg.start, cfg.heading_deg, cfg.airspeed = u.position, u.heading_deg, u.airspeed_mps
        lf, minv, maxv, radius = u.max_load_factor, u.min_airspeed_mps, u.max_airspeed_mps, u.acceptance_radius_m
    if a.sysid is not None:
        cfg.sysid = a.sysid
    if a.uav and not cfg.uav_id:
        cfg.uav_id = a.uav
    if not cfg.uav_id:
        cfg.uav_id = f"sys{cfg.sysid}"
    if a.origin:
        cfg.origin = geo.Origin(*a.origin)
    if a.home:
        cfg.home = tuple(a.home)
    if a.position:
        cfg.start = tuple(a.position)
    if a.heading is not None:
        cfg.heading_deg = a.heading
    if a.airspeed is not None:
        cfg.airspeed = a.airspeed
    minv = a.min_airspeed if a.min_airspeed is not None else minv
    maxv = a.max_airspeed if a.max_airspeed is not None else maxv
    lim = Limits(
        load_factor=a.load_factor or lf or 1.414,
        max_accel=a.max_accel,
        max_climb=a.max_climb if a.max_climb is not None else 5.0,
        max_sink=a.max_sink if a.max_sink is not None else 5.0,
        roll_rate=math.radians(a.roll_rate),
        # no range written or given: ArduPlane's (plane.parm), which PARAM_REQUEST_READ reports
        min_airspeed=minv if minv is not None else ApParams.AIRSPEED_MIN,
        max_airspeed=maxv if maxv is not None else ApParams.AIRSPEED_MAX,
        lookahead_s=a.lookahead_s, lookahead_min=a.lookahead_min,
        lookahead3d_r=a.lookahead3d_r, lookahead3d_s=a.lookahead3d_s)
    lim.min_airspeed = min(lim.min_airspeed, cfg.airspeed)
    lim.max_airspeed = max(lim.max_airspeed, cfg.airspeed)
    cfg.limits = lim
    cfg.wp_radius = a.wp_radius if a.wp_radius is not None else (radius if radius is not None else 10.0)
    cfg.loiter_radius = a.loiter_radius if a.loiter_radius is not None else 60.0
    cfg.rtl_alt = a.rtl_alt
    cfg.wind_n, cfg.wind_e = a.wind_north, a.wind_east
    # ArduPlane parameters of the "ap" model: plane.parm, then what the file and flags say
    ap = ApParams(AIRSPEED_CRUISE=cfg.airspeed)
    for name, value, given in (("AIRSPEED_MIN", minv, minv is not None), ("AIRSPEED_MAX", maxv, maxv is not None),
                               ("TECS_CLMB_MAX", a.max_climb, a.max_climb is not None),
                               ("TECS_SINK_MAX", a.max_sink, a.max_sink is not None),
                               ("WP_RADIUS", a.wp_radius, a.wp_radius is not None),
                               ("NAVL1_PERIOD", a.navl1_period, a.navl1_period is not None),
                               ("WP_LOITER_RAD", a.loiter_radius, a.loiter_radius is not None)):
        if given:
            ap.set(name, value)
    ap.AIRSPEED_MIN = min(ap.AIRSPEED_MIN, cfg.airspeed)
    ap.AIRSPEED_MAX = max(ap.AIRSPEED_MAX, cfg.airspeed)
    for name, value in a.param:
        try:
            v = float(value)
        except ValueError:
            raise SystemExit(f"--param {name} {value}: the value is not a number")
        if not ap.set(name.upper(), v):
            raise SystemExit(f"--param {name}: not a parameter of the ap model (known: {', '.join(ApParams.names())})")
    cfg.ap = ap
    cfg.gust_std, cfg.gust_tau = a.gust_std, a.gust_tau
    cfg.wind_seed = None if a.seed is None else a.seed * 1000003 + 17  # its own stream, apart from the faults'
    cfg.gps_delay_s = a.gps_delay
    cfg.request_int = a.request_int
    cfg.ardupilot_readback = a.ardupilot_readback
    cfg.rerequest_ms = a.rerequest_ms
    cfg.ack_delay_ms = a.ack_delay_ms
    cfg.refuse_modes = tuple(a.refuse_mode)
    cfg.opaque_ids = a.opaque_id
    cfg.navl1_period = a.navl1_period if a.navl1_period is not None else 15.0
    cfg.armed = a.armed
    cfg.idle = a.idle
    cfg.handover = a.handover
    cfg.guidance = a.guidance
    cfg.mode = {v: k for k, v in MODE_NAMES.items()}[a.mode]
    return cfg


class EventLog:
    def __init__(self, path: str | None):
        self.fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644) if path else None

    def write(self, ev: dict):
        if self.fd is not None:
            os.write(self.fd, (json.dumps(ev, separators=(",", ":")) + "\n").encode())

    def close(self):
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


def main(argv=None) -> int:
    a = parser().parse_args(argv)
    if a.speedup <= 0 or a.dt <= 0:
        raise SystemExit("--speedup and --dt must be positive")
    if a.gust_std < 0 or a.gust_tau <= 0:
        raise SystemExit("--gust-std must be >= 0 and --gust-tau positive")
    cfg = build_config(a)
    url = f"udpin:0.0.0.0:{a.listen}" if a.listen else a.gcs
    transport = open_transport(url, a.source_port)
    link = Link(transport, Faults(a.drop, a.dup, a.delay, a.fault_dir), a.seed)
    codec = Codec(cfg.sysid, cfg.compid)
    t0 = 0.0
    if a.sim_epoch is not None:
        t0 = max(0.0, (time.time() - a.sim_epoch) * a.speedup)
    veh = Vehicle(cfg, t0)
    log = EventLog(a.log)
    stop = {"sig": None}

    def on_signal(signum, _frame):
        stop["sig"] = signum

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    local = transport.local_address()
    if not a.quiet:
        print(f"stub {cfg.uav_id} sysid {cfg.sysid}: {url} from {local[0]}:{local[1]}, speedup {a.speedup:g}",
              file=sys.stderr, flush=True)
    veh._event("link", gcs=url, local_port=local[1], speedup=a.speedup)
    pos_interval = 1.0 / a.log_positions if a.log_positions > 0 else 0.0
    next_pos = 0.0
    wall0 = time.monotonic()
    sim0 = veh.sim_t
    try:
        while stop["sig"] is None:
            now = time.monotonic()
            now_ms = now * 1000.0
            for data in link.poll(now_ms):
                for m in codec.decode(data):
                    veh.handle(m, int(now_ms))
            veh.tick(int(now_ms))
            target = sim0 + (now - wall0) * a.speedup
            steps = 0
            while veh.sim_t + a.dt <= target + 1e-9 and steps < 500:
                veh.step(a.dt)
                steps += 1
                if pos_interval and veh.sim_t + 1e-9 >= next_pos:
                    next_pos = veh.sim_t + pos_interval
                    veh._event("pos", heading_deg=round(math.degrees(veh.ac.state.heading), 2),
                               airspeed=round(veh.ac.state.airspeed, 3), bank_deg=round(math.degrees(veh.ac.state.bank), 2),
                               mode=MODE_NAMES.get(veh.mode), seq=veh.cur if veh.mode == AUTO else None)
                # flush as we go so that telemetry is not bunched up at high speedups
                if len(veh.outbox) > 20:
                    break
            if steps >= 500 or target - veh.sim_t > 1.0:
                # too slow for this speedup: let simulated time fall behind rather than jump
                veh._event("lag", behind_s=round(target - veh.sim_t, 3))
                wall0, sim0 = now, veh.sim_t
            for m in veh.drain():
                link.send(codec.encode(m), now_ms)
            wall_t = time.time()
            for ev in veh.events:
                ev["wall_time"] = round(wall_t, 3)
                log.write(ev)
            veh.events.clear()
            if a.duration and veh.sim_t - veh.t0 >= a.duration:
                break
            # sleep until the next physics step, a delayed packet, or input
            next_wall = wall0 + (veh.sim_t + a.dt - sim0) / a.speedup
            timeout = next_wall - time.monotonic()
            d = link.next_deadline()
            if d is not None:
                timeout = min(timeout, d / 1000.0 - time.monotonic())
            timeout = min(timeout, 0.05)
            if timeout > 0:
                link.wait(timeout)
    finally:
        veh._event("exit", reason="signal" if stop["sig"] else "duration", link_stats=link.inj.stats,
                   mission_stats=veh.server.stats, bad_packets=codec.bad)
        for ev in veh.events:
            ev["wall_time"] = round(time.time(), 3)
            log.write(ev)
        log.close()
        link.close()
    return 0
