"""One scripted sequence of GCS exchanges, run against a vehicle (the stub or a real
ArduPlane SITL) over its UDP link; the replies are normalised so that two runs can be
compared: what legitimately differs (ids, timestamps, positions, sensor noise, boot texts,
how far away a waypoint was when it was reached) is dropped or reduced, what a GCS relies
on (results, message kinds, seqs, counts, frames, parameter values and types, stream
intervals, the order of mission events) is kept.

The vehicle must be configured alike for the comparison to mean anything: ArduPlane with
ArduPilot's plane.parm and `--home HOME`; the stub with the same home and the plane.parm
values (`stub_args()`). It boots at the home position (ArduPlane on the ground, the stub
already flying; steps that differ only by that say so in their normalisation).

Phases: (1) before the flight: heartbeat, arming before the GPS fix, default stream
rates, parameters, mission upload (with a download attempt during it) and read-back,
set-current in MANUAL (to a DO item, out of range, by message), DO_CHANGE_SPEED outside
AUTO, message intervals, REQUEST_MESSAGE, unknown commands; GPS fix, home, arming.
(2) MISSION_START in MANUAL flies the mission to its loiter (not compared in detail: a
ground take-off and the stub's in-flight one differ). (3) In AUTO on the loiter:
MISSION_START and AUTO again (ignored), DO_CHANGE_SPEED in and out of limits, set-current
to the DO item (restart; the reached/started events in order), to the current NAV item,
a new upload in flight, clear-all refused, disarm refused, RTL and back.
"""

from __future__ import annotations

import json
import math
import re
import statistics
import time

from . import geo
from .gcsclient import Gcs, item_int, param_name
from .mav import MissionCount, mavlink as C

SYSID = 7
HOME = (-35.363261, 149.165230, 584.0)
HOME_HEADING = 90.0
# ArduPilot's plane.parm values the stub must be given to compare parameter values.
PLANE_PARM = {"AIRSPEED_CRUISE": 22.0, "AIRSPEED_MIN": 10.0, "AIRSPEED_MAX": 30.0, "ROLL_LIMIT_DEG": 65.0,
              "TECS_CLMB_MAX": 5.0, "TECS_SINK_MAX": 5.0, "NAVL1_PERIOD": 15.0, "WP_RADIUS": 50.0,
              "WP_LOITER_RAD": 80.0}
PARAM_NAMES = ["AIRSPEED_CRUISE", "AIRSPEED_MIN", "AIRSPEED_MAX", "ROLL_LIMIT_DEG", "TECS_CLMB_MAX",
               "TECS_SINK_MAX", "NAVL1_PERIOD", "WP_RADIUS", "WP_LOITER_RAD", "SYSID_THISMAV",
               "MAV_SYSID", "NO_SUCH_PARAM"]
# messages whose default rate the stub emulates (ArduPlane sends many more)
RATE_MSGS = ["HEARTBEAT", "SYS_STATUS", "GPS_RAW_INT", "ATTITUDE", "GLOBAL_POSITION_INT", "VFR_HUD",
             "MISSION_CURRENT"]
# STATUSTEXTs a GCS may act on; everything else (EKF, GPS, barometer boot chatter) is dropped
TEXT_KEEP = re.compile(r"^(Mission: |Set (airspeed|groundspeed|throttle)|Reached waypoint|Passed waypoint|Takeoff complete"
                       r"|Flight plan received|Mission complete|No ap_message|got MISSION_|Throttle (armed|disarmed)"
                       r"|Arm: |PreArm: |Param write denied|Mission upload timeout|Only \d+ items)")


def stub_args(home=HOME, sysid=SYSID) -> list[str]:
    """stub.py flags for a stub configured like ArduPlane with plane.parm at `home`."""
    lat, lon, alt = home
    lf = 1.0 / math.cos(math.radians(PLANE_PARM["ROLL_LIMIT_DEG"]))
    return ["--sysid", str(sysid), "--origin", repr(lat), repr(lon), repr(alt), "--position", "0", "0", "90",
            "--heading", repr(HOME_HEADING), "--airspeed", "22", "--min-airspeed", "10", "--max-airspeed", "30",
            "--load-factor", repr(lf), "--wp-radius", "50", "--loiter-radius", "80", "--gps-delay", "12"]


def arduplane_args(sysid=SYSID, home=HOME) -> list[str]:
    lat, lon, alt = home
    return ["--model", "plane", "--sysid", str(sysid), "-w", "--home", f"{lat},{lon},{alt},{HOME_HEADING}"]


def text_of(m) -> str:
    t = m.text
    if isinstance(t, bytes):
        t = t.decode(errors="replace")
    return t.rstrip("\x00")


def norm_text(t: str) -> str:
    t = re.sub(r"^(Reached|Passed) waypoint #(\d+) dist \d+m$", r"waypoint #\2 done", t)
    t = re.sub(r"^Takeoff complete at [-\d.]+m$", "Takeoff complete at <alt>m", t)
    t = re.sub(r"^(Arm|PreArm): .*$", r"\1: <reason>", t)
    return t


class Script:
    """Runs the sequence on `gcs` (a UDP socket the vehicle sends to) and records steps."""

    def __init__(self, gcs: Gcs, sysid: int = SYSID, home=HOME, wall_per_sim: float = 0.1):
        self.g = gcs
        self.s = sysid
        self.home = home
        self.origin = geo.Origin(*home)
        self.wall_per_sim = wall_per_sim  # 1 / speedup
        self.steps: list[dict] = []

    # -- recording -----------------------------------------------------------------------
    def rec(self, step: str, **data):
        self.steps.append({"step": step, **data})

    def sim(self) -> float:
        return self.g.boot_ms.get(self.s, 0) / 1000.0

    def wall(self, sim_s: float) -> float:
        return sim_s * self.wall_per_sim + 0.5

    def mine(self, m) -> bool:
        return m.get_srcSystem() == self.s and m.get_srcComponent() == 1

    def gather(self, sim_s: float, extra: list | None = None) -> list:
        """Everything from the vehicle for `sim_s` simulated seconds (by its clock)."""
        out = list(extra or [])
        t_end = self.sim() + sim_s
        wall_end = time.monotonic() + self.wall(sim_s) * 3 + 2.0
        while time.monotonic() < wall_end:
            m = self.g.next(0.1)
            if m is not None and self.mine(m):
                out.append(m)
            if self.sim() >= t_end:
                break
        return out

    def wait(self, pred, sim_s: float, what: str, keep: list | None = None):
        wall_end = time.monotonic() + self.wall(sim_s) * 3 + 5.0
        t_end = self.sim() + sim_s
        while time.monotonic() < wall_end and (self.sim() < t_end or self.sim() == 0):
            m = self.g.next(0.1)
            if m is None or not self.mine(m):
                continue
            if keep is not None:
                keep.append(m)
            if pred(m):
                return m
        raise AssertionError(f"conformance: no {what} within {sim_s:g} simulated s (vehicle clock {self.sim():.1f} s)")

    @staticmethod
    def ack(a) -> dict | None:
        if a is None:
            return None
        return {"result": int(a.result), "progress": int(a.progress), "result_param2": int(a.result_param2),
                "target": [int(a.target_system), int(a.target_component)]}

    def state_before(self, msgs) -> tuple:
        """The last MISSION_CURRENT (as a list) and custom mode received before the first of
        `msgs` (from the GCS's log of everything received)."""
        first = msgs[0] if msgs else None
        mc = mode = None
        for _, m in self.g.log:
            if m is first:
                break
            if not self.mine(m):
                continue
            if m.get_type() == "MISSION_CURRENT":
                mc = self.mc(m)
            elif m.get_type() == "HEARTBEAT":
                mode = m.custom_mode
        return mc, mode

    def events(self, msgs, kinds=("text", "reached", "current", "mode", "mission_ack")) -> dict:
        """The GCS-relevant events among `msgs`, one ordered list per kind: kept texts
        ([severity, text]), MISSION_ITEM_REACHED seqs, changes of MISSION_CURRENT and of the mode
        (against what was received before), MISSION_ACK results. Kinds are kept apart because
        ArduPlane sends them from separate queues: their relative order is not a protocol fact."""
        out: dict[str, list] = {}
        last_mc, last_mode = self.state_before(msgs)
        for m in msgs:
            t = m.get_type()
            if t == "STATUSTEXT":
                txt = text_of(m)
                if TEXT_KEEP.match(txt):
                    out.setdefault("text", []).append([m.severity, norm_text(txt)])
            elif t == "MISSION_ITEM_REACHED":
                out.setdefault("reached", []).append(m.seq)
            elif t == "MISSION_CURRENT" and self.mc(m) != last_mc:
                last_mc = self.mc(m)
                out.setdefault("current", []).append(last_mc)
            elif t == "HEARTBEAT" and m.custom_mode != last_mode:
                last_mode = m.custom_mode
                out.setdefault("mode", []).append(m.custom_mode)
            elif t == "MISSION_ACK":
                out.setdefault("mission_ack", []).append(m.type)
        return {k: v for k, v in out.items() if k in kinds}

    def command(self, cmd, params=(), sim_after: float = 1.0, tries: int = 3):
        col = []
        a = self.g.command_long(self.s, cmd, params, timeout=max(1.0, self.wall(1.0)), tries=tries, collect=col)
        col = [m for m in col if self.mine(m)]
        return a, self.gather(sim_after, col)

    @staticmethod
    def first(msgs, t):
        for m in msgs:
            if m.get_type() == t:
                return m
        return None

    @staticmethod
    def hb(m) -> dict:
        return {"type": m.type, "autopilot": m.autopilot, "base_mode": m.base_mode, "custom_mode": m.custom_mode,
                "system_status": m.system_status}

    def mc(self, m) -> list:
        return [m.seq, m.total, m.mission_state, m.mission_mode, m.mission_id]

    def next_current(self, sim_s: float = 3.0):
        return self.wait(lambda m: m.get_type() == "MISSION_CURRENT", sim_s, "MISSION_CURRENT")

    # -- the mission -----------------------------------------------------------------------
    def ll(self, e, n):
        lat, lon, _ = self.origin.enu_to_geodetic(e, n, 0.0)
        return lat, lon

    def mission(self, loiter_at=(500.0, 0.0)):
        s = self.s
        lat, lon, alt = self.home
        return [
            item_int(s, 0, 16, 0, lat=lat, lon=lon, alt=alt),
            item_int(s, 1, 178, 2, p=(0, 25, -1, 0)),
            item_int(s, 2, 22, 6, p=(15, 0, 0, 0), alt=50),
            item_int(s, 3, 16, 6, p=(5, 0, 0, 7), lat=self.ll(0, 500)[0], lon=self.ll(0, 500)[1], alt=80),
            item_int(s, 4, 178, 2, p=(0, 20, -1, 0)),
            item_int(s, 5, 16, 6, p=(0, 20.7, 0, 0), lat=self.ll(500, 500)[0], lon=self.ll(500, 500)[1], alt=80.456),
            item_int(s, 6, 17, 6, p=(0, 0, -120, 0), lat=self.ll(*loiter_at)[0], lon=self.ll(*loiter_at)[1], alt=80),
        ]

    def item(self, m, seq0_home=True) -> dict:
        d = {"seq": m.seq, "frame": m.frame, "command": m.command, "current": m.current,
             "autocontinue": m.autocontinue, "params": [round(float(v), 4) for v in (m.param1, m.param2, m.param3,
                                                                                        m.param4)]}
        if m.get_type() == "MISSION_ITEM":
            x, y = int(round(m.x * 1e7)), int(round(m.y * 1e7))
            d["type"] = "MISSION_ITEM"
        else:
            x, y = m.x, m.y
            d["type"] = "MISSION_ITEM_INT"
        if m.seq == 0 and seq0_home:
            # home: where the vehicle put it (GPS noise on ArduPlane): to ~1 m
            d["x"], d["y"], d["z"] = round(x / 1e7, 5), round(y / 1e7, 5), round(float(m.z))
        else:
            d["x"], d["y"], d["z"] = x, y, round(float(m.z), 3)
        return d

    # -- phases ----------------------------------------------------------------------------
    def run(self) -> list[dict]:
        g, s = self.g, self.s
        g.log = []  # every message received: state_before() reads it
        hb0 = g.wait(lambda m: m.get_type() == "HEARTBEAT" and self.mine(m) and m.custom_mode != 16, 30.0,
                     "the vehicle's first heartbeat")
        self.rec("heartbeat_at_boot", **self.hb(hb0))

        # arming before the GPS fix
        a, msgs = self.command(C.MAV_CMD_COMPONENT_ARM_DISARM, [1], sim_after=1.0, tries=1)
        texts = sorted({norm_text(text_of(m)) for m in msgs if m.get_type() == "STATUSTEXT"
                        and TEXT_KEEP.match(text_of(m))})  # which checks fail differs: one line suffices
        sev = sorted({m.severity for m in msgs if m.get_type() == "STATUSTEXT" and text_of(m).startswith("Arm: ")})
        self.rec("arm_before_fix", ack=self.ack(a), texts=texts, severities=sev)

        # default stream rates (before any SET_MESSAGE_INTERVAL / REQUEST_DATA_STREAM)
        msgs = self.gather(8.0)
        self.rec("default_rates_ms", **rates(msgs, self))

        # parameters
        got = {}
        for name in PARAM_NAMES:
            v = g.param_read(s, name, timeout=max(0.5, self.wall(1.0)), tries=2)
            got[name] = None if v is None else {"value": round(float(v.param_value), 4), "type": v.param_type,
                                                "index": v.param_index, "count_positive": v.param_count > 0}
        self.rec("param_read_by_name", params=got)
        v = g.param_read(s, "", index=0, timeout=max(0.5, self.wall(1.0)), tries=2)
        self.rec("param_read_by_index_0", answered=v is not None, index=None if v is None else v.param_index)
        v = g.param_read(s, "WP_RADIUS", index=10000, timeout=max(0.5, self.wall(1.0)), tries=1)
        self.rec("param_read_bad_index_with_name", answered=v is not None)
        v = g.param_set(s, "WP_RADIUS", 45.0, C.MAV_PARAM_TYPE_INT16, timeout=max(0.5, self.wall(1.0)))
        self.rec("param_set", reply=None if v is None else {"name": param_name(v), "value": v.param_value,
                                                             "type": v.param_type, "index": v.param_index})
        g.param_set(s, "WP_RADIUS", 50.0, C.MAV_PARAM_TYPE_INT16, timeout=max(0.5, self.wall(1.0)))
        v = g.param_set(s, "NO_SUCH_PARAM", 1.0, timeout=max(0.5, self.wall(1.0)), tries=1)
        self.rec("param_set_unknown", answered=v is not None)

        # mission upload, with a download attempt in the middle
        items = self.mission()
        g.send(MissionCount(s, 1, len(items), 0, 0), s)
        first = self.wait(lambda m: m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"), 2.0,
                          "the first upload request")
        g.send(C.MAVLink_mission_request_list_message(s, 1, 0), s)
        during = self.wait(lambda m: m.get_type() in ("MISSION_ACK", "MISSION_COUNT"), 2.0,
                           "an answer to MISSION_REQUEST_LIST during an upload")
        self.rec("download_during_upload", type=during.get_type(),
                 result=during.type if during.get_type() == "MISSION_ACK" else None)
        tr = [first]
        g.send(items[first.seq], s)
        ack = None
        while ack is None:
            m = self.wait(lambda m: m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"), 5.0,
                          "the next upload request")
            tr.append(m)
            if m.get_type() == "MISSION_ACK":
                ack = m
            else:
                g.send(items[m.seq], s)
        after = self.gather(1.0)
        reqs = []
        for m in tr[:-1]:
            if not reqs or reqs[-1] != [m.get_type(), m.seq]:
                reqs.append([m.get_type(), m.seq])
        self.rec("upload", requests=reqs, ack={"result": ack.type, "mission_type": ack.mission_type,
                                               "opaque_id": ack.opaque_id, "target": [ack.target_system,
                                                                                       ack.target_component]},
                 events=self.events(after, ("text", "mission_ack")))
        mc = self.first(after, "MISSION_CURRENT") or self.next_current()
        self.rec("mission_current_after_upload", current=self.mc(mc))
        g.send(items[6], s)
        m = self.wait(lambda m: m.get_type() == "MISSION_ACK", 2.0, "an answer to an item sent after the upload")
        self.rec("item_after_upload", result=m.type)

        # read back
        res = g.download(s, use_int=True, timeout=max(1.0, self.wall(2.0)))
        assert res is not None, "conformance: download failed"
        cnt, got_items = res
        self.rec("download_int", count=cnt.count, opaque_id=cnt.opaque_id, items=[self.item(m) for m in got_items])
        g.send(C.MAVLink_mission_request_message(s, 1, 1, 0), s)
        col = []
        it = self.wait(lambda m: m.get_type() == "MISSION_ITEM", 2.0, "MISSION_ITEM for a MISSION_REQUEST", keep=col)
        col += self.gather(0.5)
        self.rec("download_float_item_1", item=self.item(it), events=self.events(col, ("text",)))
        g.send(C.MAVLink_mission_request_int_message(s, 1, 99, 0), s)
        col = self.gather(1.0)
        self.rec("download_past_end", replies=[[m.get_type(), m.count if m.get_type() == "MISSION_COUNT" else m.type]
                                               for m in col if m.get_type() in ("MISSION_COUNT", "MISSION_ACK")])

        # set-current before flying
        a, msgs = self.command(C.MAV_CMD_DO_SET_MISSION_CURRENT, [1], sim_after=1.5)
        self.rec("set_current_do_item_manual", ack=self.ack(a), events=self.events(msgs))
        a, msgs = self.command(C.MAV_CMD_DO_SET_MISSION_CURRENT, [99], sim_after=1.0)
        self.rec("set_current_out_of_range", ack=self.ack(a), events=self.events(msgs))
        g.send(C.MAVLink_mission_set_current_message(s, 1, 1), s)
        msgs = self.gather(2.5)
        seqs = [m.seq for m in msgs if m.get_type() == "MISSION_CURRENT"]
        # ArduPlane echoes the requested seq once, then reports the NAV item again
        self.rec("mission_set_current_message_do_item", echo=1 in seqs, last=seqs[-1] if seqs else None)
        a, msgs = self.command(C.MAV_CMD_DO_CHANGE_SPEED, [0, 25, -1], sim_after=0.5)
        self.rec("change_speed_manual", ack=self.ack(a), events=self.events(msgs))

        # message intervals and requests
        a, msgs = self.command(C.MAV_CMD_SET_MESSAGE_INTERVAL, [33, 200000], sim_after=4.0)
        gpi = [m.time_boot_ms for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"]
        dts = [b - a_ for a_, b in zip(gpi, gpi[1:])]
        self.rec("set_interval_position_200ms", ack=self.ack(a),
                 median_ms=round(statistics.median(dts[1:]) / 50) * 50 if len(dts) > 2 else None)
        a, msgs = self.command(C.MAV_CMD_SET_MESSAGE_INTERVAL, [74, -1], sim_after=0.2)
        msgs = self.gather(3.0)
        self.rec("set_interval_disable_vfr_hud", ack=self.ack(a),
                 vfr_hud_in_3s=sum(1 for m in msgs if m.get_type() == "VFR_HUD"))
        a, msgs = self.command(C.MAV_CMD_SET_MESSAGE_INTERVAL, [74, 0], sim_after=4.0)
        self.rec("set_interval_default_vfr_hud", ack=self.ack(a),
                 vfr_hud_in_4s=sum(1 for m in msgs if m.get_type() == "VFR_HUD") >= 3)
        a, msgs = self.command(C.MAV_CMD_SET_MESSAGE_INTERVAL, [9999, 100000], sim_after=0.5)
        self.rec("set_interval_unknown_id", ack=self.ack(a), events=self.events(msgs))
        a, msgs = self.command(C.MAV_CMD_GET_MESSAGE_INTERVAL, [33], sim_after=0.3)
        mi = [m for m in msgs if m.get_type() == "MESSAGE_INTERVAL"]
        self.rec("get_interval_position", ack=self.ack(a),
                 reply=[[m.message_id, m.interval_us] for m in mi][:1])
        a, msgs = self.command(C.MAV_CMD_REQUEST_MESSAGE, [9999], sim_after=0.3)
        self.rec("request_message_unknown", ack=self.ack(a))
        a, msgs = self.command(C.MAV_CMD_REQUEST_MESSAGE, [148], sim_after=0.3)
        av = self.first(msgs, "AUTOPILOT_VERSION")
        self.rec("request_autopilot_version", ack=self.ack(a),
                 reply=None if av is None else {"capabilities": av.capabilities,
                                                "flight_sw_version": av.flight_sw_version})
        a, msgs = self.command(31000, [], sim_after=0.3)
        self.rec("unknown_command", ack=self.ack(a))
        a, msgs = self.command(C.MAV_CMD_DO_SET_MODE, [C.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 99], sim_after=0.3)
        self.rec("set_mode_unknown", ack=self.ack(a))
        a, msgs = self.command(C.MAV_CMD_COMPONENT_ARM_DISARM, [0], sim_after=0.3)
        self.rec("disarm_when_disarmed", ack=self.ack(a))
        a, msgs = self.command(C.MAV_CMD_COMPONENT_ARM_DISARM, [0.5], sim_after=0.3)
        self.rec("arm_param1_half", ack=self.ack(a))

        # GPS fix, home, arming
        self.wait(lambda m: m.get_type() == "GPS_RAW_INT" and m.fix_type >= 3, 60.0, "a 3D GPS fix")
        self.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT" and m.lat != 0, 30.0, "a valid position")
        a, msgs = self.command(C.MAV_CMD_REQUEST_MESSAGE, [242], sim_after=0.5)
        hp = self.first(msgs, "HOME_POSITION")
        self.rec("request_home", ack=self.ack(a),
                 reply=None if hp is None else [round(hp.latitude / 1e7, 5), round(hp.longitude / 1e7, 5),
                                                round(hp.altitude / 1000.0)])
        tries = 0
        while True:
            tries += 1
            a, msgs = self.command(C.MAV_CMD_COMPONENT_ARM_DISARM, [1], sim_after=0.5, tries=1)
            if a is not None and a.result == C.MAV_RESULT_ACCEPTED:
                break
            assert tries < 40, f"conformance: cannot arm: {a}"
            self.gather(1.5)
        hb = self.wait(lambda m: m.get_type() == "HEARTBEAT", 3.0, "a heartbeat after arming", keep=msgs)
        self.rec("arm_after_fix", ack=self.ack(a),
                 texts=self.events(msgs, ("text",)),
                 # system_status: ArduPlane is on the ground (STANDBY), the stub flying (ACTIVE)
                 heartbeat={"base_mode": hb.base_mode, "custom_mode": hb.custom_mode})
        a, msgs = self.command(C.MAV_CMD_COMPONENT_ARM_DISARM, [1], sim_after=0.3)
        self.rec("arm_when_armed", ack=self.ack(a))

        # phase 2: MISSION_START in MANUAL flies the mission to its loiter (DO 1 was made current)
        a, msgs = self.command(C.MAV_CMD_MISSION_START, [0, 0], sim_after=1.0)
        ev = self.events(msgs, ("mode", "text"))
        # the first three texts: ArduPlane on the ground then climbs, the stub's take-off completes at once
        self.rec("mission_start_manual", ack=self.ack(a), mode=ev.get("mode"), first_texts=ev.get("text", [])[:3])
        self.wait(lambda m: m.get_type() == "MISSION_CURRENT" and m.seq == 6, 300.0, "the loiter (seq 6)")
        self.wait(lambda m: m.get_type() == "GLOBAL_POSITION_INT" and abs(m.relative_alt / 1000.0 - 80.0) < 3.0,
                  120.0, "the loiter's altitude")
        self.gather(5.0)

        # phase 3: in AUTO, flying the loiter
        msgs = self.gather(2.0)
        hb = self.first(msgs, "HEARTBEAT") or self.wait(lambda m: m.get_type() == "HEARTBEAT", 2.0, "heartbeat")
        self.rec("heartbeat_auto_flying", **self.hb(hb))
        a, msgs = self.command(C.MAV_CMD_REQUEST_MESSAGE, [245], sim_after=0.5)
        es = self.first(msgs, "EXTENDED_SYS_STATE")
        self.rec("extended_sys_state_flying", ack=self.ack(a),
                 reply=None if es is None else [es.vtol_state, es.landed_state])
        a, msgs = self.command(C.MAV_CMD_MISSION_START, [0, 0], sim_after=2.0)
        self.rec("mission_start_in_auto", ack=self.ack(a), events=self.events(msgs))
        a, msgs = self.command(C.MAV_CMD_MISSION_START, [3, 5], sim_after=1.0)
        self.rec("mission_start_in_auto_first_last", ack=self.ack(a), events=self.events(msgs))
        a, msgs = self.command(C.MAV_CMD_DO_SET_MODE, [C.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 10], sim_after=1.0)
        self.rec("set_mode_auto_in_auto", ack=self.ack(a), events=self.events(msgs))
        for name, p in [("25", [0, 25, -1]), ("5_below_min", [0, 5, -1]), ("50_above_max", [0, 50, -1]),
                        ("10_min", [0, 10, -1]), ("30_max", [0, 30, -1]), ("30.5", [0, 30.5, -1]),
                        ("cruise_-2", [0, -2, -1]), ("groundspeed_15", [1, 15, -1]), ("groundspeed_0", [1, 0, -1])]:
            a, msgs = self.command(C.MAV_CMD_DO_CHANGE_SPEED, p, sim_after=0.3)
            self.rec(f"change_speed_auto_{name}", ack=self.ack(a), texts=self.events(msgs, ("text",)))

        # set-current to the DO item while flying AUTO: a restart from it
        a, msgs = self.command(C.MAV_CMD_DO_SET_MISSION_CURRENT, [1], sim_after=0.5)
        col = list(msgs)
        self.wait(lambda m: m.get_type() == "MISSION_CURRENT" and m.seq == 6, 200.0, "the loiter again", keep=col)
        col += self.gather(4.0)
        self.rec("set_current_do_item_auto", ack=self.ack(a), events=self.events(col, ("text", "reached", "current")))
        a, msgs = self.command(C.MAV_CMD_DO_SET_MISSION_CURRENT, [6], sim_after=2.0)
        self.rec("set_current_current_nav_item", ack=self.ack(a),
                 events=self.events(msgs, ("text", "reached", "current")))

        # a new plan while flying: the current item keeps flying until set-current
        items = self.mission(loiter_at=(-300.0, 200.0))
        ack = g.upload(s, items, timeout=max(2.0, self.wall(5.0)))
        msgs = self.gather(2.0)
        self.rec("upload_in_flight", ack=None if ack is None else ack.type,
                 events=self.events(msgs, ("text", "current", "reached")))
        g.send(C.MAVLink_mission_clear_all_message(s, 1, 0), s)
        m = self.wait(lambda m: m.get_type() == "MISSION_ACK", 2.0, "an answer to MISSION_CLEAR_ALL")
        self.rec("clear_all_in_flight", result=m.type)
        a, msgs = self.command(C.MAV_CMD_COMPONENT_ARM_DISARM, [0], sim_after=0.5)
        self.rec("disarm_in_flight", ack=self.ack(a))
        a, msgs = self.command(C.MAV_CMD_NAV_RETURN_TO_LAUNCH, [], sim_after=2.0)
        self.rec("rtl", ack=self.ack(a), events=self.events(msgs))
        a, msgs = self.command(C.MAV_CMD_MISSION_START, [0, 0], sim_after=2.0)
        self.rec("mission_start_from_rtl", ack=self.ack(a), events=self.events(msgs))
        a, msgs = self.command(C.MAV_CMD_NAV_LOITER_UNLIM, [], sim_after=2.0)
        self.rec("loiter_command", ack=self.ack(a), events=self.events(msgs, ("mode",)))
        return self.steps


def dedup(xs):
    out = []
    for x in xs:
        if not out or out[-1] != x:
            out.append(x)
    return out


def rates(msgs, script: Script) -> dict:
    """Median interval (ms of simulated time, to 250 ms) per message kind. Messages without
    a clock of their own are timed by the vehicle's latest clock at reception."""
    times: dict[str, list[float]] = {}
    clock = None
    for m in msgs:
        tb = getattr(m, "time_boot_ms", None)
        if isinstance(tb, int) and m.get_type() != "TIMESYNC":
            clock = tb
        t = m.get_type()
        if t in RATE_MSGS:
            times.setdefault(t, []).append(tb if isinstance(tb, int) else clock)
    out = {}
    for t in RATE_MSGS:
        ts = [x for x in times.get(t, []) if x is not None]
        if len(ts) < 3:
            out[t] = None
            continue
        dts = [b - a for a, b in zip(ts, ts[1:])]
        out[t] = int(round(statistics.median(dts) / 250.0) * 250)
    return out


def compare(golden: list[dict], other: list[dict]) -> list[str]:
    """Differences between two normalised transcripts, one line each ([] when equal)."""
    diffs = []
    gs, os_ = [s["step"] for s in golden], [s["step"] for s in other]
    if gs != os_:
        diffs.append(f"steps differ: {gs} vs {os_}")
    for a, b in zip(golden, other):
        if a != b:
            for k in sorted(set(a) | set(b)):
                if a.get(k) != b.get(k):
                    diffs.append(f"{a['step']}.{k}: {json.dumps(a.get(k))} != {json.dumps(b.get(k))}")
    return diffs


def roundtrip(steps: list[dict]) -> list[dict]:
    """As stored in JSON (tuples become lists)."""
    return json.loads(json.dumps(steps))


def run_stub(speedup: float = 20.0, python: str | None = None, extra: list[str] | None = None) -> list[dict]:
    """The sequence against `stub.py` as a child process on a loopback UDP port."""
    import os
    import subprocess
    import sys

    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    g = Gcs.udp_listen()
    cmd = [python or sys.executable, os.path.join(here, "stub.py"), *stub_args(), "--gcs",
           f"udp:127.0.0.1:{g.port}", "--speedup", repr(speedup), "--quiet", *(extra or [])]
    p = subprocess.Popen(cmd)
    try:
        return roundtrip(Script(g, wall_per_sim=1.0 / speedup).run())
    finally:
        p.terminate()
        try:
            p.wait(5)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
        g.close()


def run_arduplane(binary: str, defaults: str, instance: int = 0, speedup: float = 10.0) -> list[dict]:
    """The sequence against a real ArduPlane SITL (own temp dir, `-I instance`)."""
    import shutil
    import subprocess
    import tempfile

    from .harness import die_with_parent

    g = Gcs.udp_listen()
    d = tempfile.mkdtemp(prefix="rendezvous-conformance-")
    cmd = [binary, *arduplane_args(), "--speedup", f"{speedup:g}", "-I", str(instance), "--defaults", defaults,
           "--serial0", "tcp:0", "--serial1", f"udpclient:127.0.0.1:{g.port}", "--serial2", "none"]
    with open(f"{d}/arduplane.log", "wb") as out:
        p = subprocess.Popen(cmd, cwd=d, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                             preexec_fn=die_with_parent)
    try:
        return roundtrip(Script(g, wall_per_sim=1.0 / speedup).run())
    finally:
        p.terminate()
        try:
            p.wait(5)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
        g.close()
        shutil.rmtree(d, ignore_errors=True)


def main(argv=None) -> int:
    """`python -m rendezvous_sitl.conformance [--arduplane] [--out FILE]`: run once, print
    or write the transcript (the golden file is recorded this way from ArduPlane)."""
    import argparse
    import sys

    from .harness import find_binary

    ap = argparse.ArgumentParser(prog="conformance")
    ap.add_argument("--arduplane", action="store_true", help="run against ArduPlane SITL (else the stub)")
    ap.add_argument("--instance", type=int, default=0)
    ap.add_argument("--out", help="write the transcript here (JSON)")
    a = ap.parse_args(argv)
    if a.arduplane:
        exe, defaults = find_binary()
        steps = run_arduplane(exe, defaults, a.instance)
    else:
        steps = run_stub()
    text = json.dumps(steps, indent=1) + "\n"
    if a.out:
        with open(a.out, "w", encoding="utf-8") as f:
            f.write(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
