"""Vehicle side of the MAVLink mission protocol, sans-IO, behaving like ArduPlane 4.5.6.

`MissionServer.handle(msg, now_ms)` and `MissionServer.tick(now_ms)` return the messages to
send (pymavlink message objects); nothing here touches a socket or a clock, so tests drive
it by feeding messages directly. `now_ms` is the vehicle's clock: ArduPilot's protocol
timers run on its own (simulated, in SITL) milliseconds, so at speedup 10 the 1 s re-request
and the 8 s upload timeout are 0.1 s and 0.8 s of wall time. The vehicle reads the stored
plan from `.items`.

ArduPlane 4.5.6 behaviour emulated (GCS_Common.cpp, MissionItemProtocol*.cpp, AP_Mission.cpp
at tag Plane-4.5.6, and the conformance transcript `tests/data/arduplane-4.5.6-conformance.json`):
- upload: MISSION_COUNT truncates the stored plan to the new count and each item is written
  as it arrives (a failed upload leaves a mix); items are requested with the legacy
  MISSION_REQUEST (MISSION_REQUEST_INT with `request_int=True`), the expected one
  re-requested more than `rerequest_ms` after the last request, the upload cancelled
  (MISSION_ACK OPERATION_CANCELLED, STATUSTEXT "Mission upload timeout") more than
  `upload_timeout_ms` after the last item; a wrong seq gets INVALID_SEQUENCE and the upload
  goes on; a COUNT from the same partner restarts it, from another is DENIED, as is an item
  from another; an item while no upload runs (e.g. the last one repeated after a lost final
  ACK) gets MAV_MISSION_ERROR; the final ACK comes at once with "Flight plan received";
  a command ArduPlane does not store is UNSUPPORTED; the first float MISSION_ITEM of an
  upload gets a warning text.
- opaque_id: 4.5.6 has none: MISSION_COUNT, MISSION_ACK (and MISSION_CURRENT.mission_id)
  carry 0. `opaque_ids=True` reports a plan CRC instead, like ArduPilot 4.6+.
- download: refused (ACK DENIED) while an upload runs; MISSION_REQUEST_LIST -> MISSION_COUNT;
  MISSION_REQUEST_INT -> MISSION_ITEM_INT, MISSION_REQUEST -> MISSION_ITEM (plus, once per
  upload cycle, a warning text); with `ardupilot_readback` items come back as AP_Mission
  stores them (frames 6 -> 3, 5 -> 0, 11 -> 10; waypoint param1/param4 dropped and its radii
  whole metres up to 255; loiter radii as stored; altitudes cut to the centimetre; DO
  items in frame 0 without a position) and item 0 is home; `current` is 1 where the item's
  *command id* equals the current NAV index (ArduPlane 4.5.6 compares those, a bug a GCS
  must not trip over); seq 0 can always be read; past the end: MISSION_COUNT +
  MAV_MISSION_ERROR.
- MISSION_CLEAR_ALL / COUNT 0: an empty plan (count 0, not even home); clearing is refused
  (MAV_MISSION_ERROR) during an upload or while armed with the mission running
  (`can_clear`).
- fence and rally: UNSUPPORTED (ArduPlane supports them; the stub does not).
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, replace

from .mav import MissionAck, MissionCount, mavlink

ACCEPTED = mavlink.MAV_MISSION_ACCEPTED
ERROR = mavlink.MAV_MISSION_ERROR
UNSUPPORTED_FRAME = mavlink.MAV_MISSION_UNSUPPORTED_FRAME
UNSUPPORTED = mavlink.MAV_MISSION_UNSUPPORTED
NO_SPACE = mavlink.MAV_MISSION_NO_SPACE
INVALID_SEQUENCE = mavlink.MAV_MISSION_INVALID_SEQUENCE
DENIED = mavlink.MAV_MISSION_DENIED
CANCELLED = mavlink.MAV_MISSION_OPERATION_CANCELLED

MISSION = 0
# Frames a mission item may use: GLOBAL, MISSION, GLOBAL_RELATIVE_ALT, GLOBAL_TERRAIN_ALT
# and their _INT twins.
SUPPORTED_FRAMES = {0, 2, 3, 5, 6, 10, 11}
READBACK_FRAME = {5: 0, 6: 3, 11: 10, 2: 0}
RELATIVE_FRAMES = {3, 6}
TERRAIN_FRAMES = {10, 11}

C = mavlink
# Commands AP_Mission 4.5.6 stores on ArduPlane (mavlink_int_to_mission_cmd; SPLINE_WAYPOINT
# is refused on Plane); anything else is MAV_MISSION_UNSUPPORTED.
STORED_COMMANDS = {
    16, 17, 18, 19, 20, 21, 22, 30, 31, 92, 93, 112, 114, 115, 177, 601, 600, 178, 179, 181, 182, 183, 184, 189,
    191, 201, 202, 203, 205, 206, 207, 218, 208, 210, 211, 222, 212, 83, 84, 85, 3000, 194, 223, 94, 213, 42600,
    215, 216, 217, 42702, 42703, 193, 1000, 2000, 2001, 531, 532, 534, 2500, 2501,
}
# Commands whose position AP_Mission keeps (stored_in_location).
LOCATION_COMMANDS = {16, 17, 18, 19, 21, 22, 30, 31, 82, 92, 179, 189, 191, 201, 84, 85, 94}


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


@dataclass(frozen=True)
class Item:
    """One stored mission item in MISSION_ITEM_INT form (x, y = lat, lon * 1e7 in global frames)."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0

    @staticmethod
    def from_msg(m) -> "Item":
        if m.get_type() == "MISSION_ITEM":  # float lat/lon in degrees
            x, y = int(round(m.x * 1e7)), int(round(m.y * 1e7))
            if m.frame not in (0, 3, 5, 6, 10, 11):
                x, y = int(round(m.x * 1e4)), int(round(m.y * 1e4))
        else:
            x, y = m.x, m.y
        return Item(m.seq, m.frame, m.command, m.current, m.autocontinue,
                    m.param1, m.param2, m.param3, m.param4, x, y, m.z)

    def to_int_msg(self, target_system: int, target_component: int):
        return mavlink.MAVLink_mission_item_int_message(
            target_system, target_component, self.seq, self.frame, self.command, self.current,
            self.autocontinue, self.param1, self.param2, self.param3, self.param4,
            self.x, self.y, self.z, MISSION)

    def to_float_msg(self, target_system: int, target_component: int):
        return mavlink.MAVLink_mission_item_message(
            target_system, target_component, self.seq, self.frame, self.command, self.current,
            self.autocontinue, self.param1, self.param2, self.param3, self.param4,
            self.x / 1e7, self.y / 1e7, self.z, MISSION)

    def packed(self) -> bytes:
        return struct.pack("<HBHBffffiif", self.seq, self.frame, self.command, self.autocontinue,
                           self.param1, self.param2, self.param3, self.param4, self.x, self.y, self.z)


def as_stored(it: Item) -> Item:
    """The item as ArduPlane 4.5.6 reads it back (AP_Mission's storage is lossy)."""
    p1, p2, p3, p4 = it.param1, it.param2, it.param3, it.param4
    cmd = it.command
    if cmd == C.MAV_CMD_NAV_WAYPOINT:
        acp = min(255, max(0, int(p2))) if p2 == p2 else 0
        passby = min(255, max(0, int(p3))) if p3 == p3 else 0
        p1, p2, p3, p4 = 0.0, float(acp), float(passby), 0.0
    elif cmd == C.MAV_CMD_NAV_LOITER_UNLIM:
        r = min(65535, int(abs(p3)))
        p1, p2, p3, p4 = 0.0, 0.0, float(-r if p3 < 0 else r), 0.0
    elif cmd == C.MAV_CMD_NAV_LOITER_TURNS:
        turns = p1 * 256.0 if 0 < p1 < 1 else p1
        turns = min(255, int(turns))
        r = abs(p3)
        radius = int(r) if r <= 255 else min(255, int(r * 0.1)) * 10
        p1 = turns / 256.0 if 0 < it.param1 < 1 else float(turns)
        p2, p3, p4 = 0.0, float(-radius if it.param3 < 0 else radius), 1.0 if p4 > 0 else 0.0
    elif cmd == C.MAV_CMD_NAV_LOITER_TIME:
        p1, p2, p3, p4 = float(min(65535, max(0, int(p1)))), 0.0, -1.0 if p3 < 0 else 1.0, 1.0 if p4 > 0 else 0.0
    elif cmd == C.MAV_CMD_NAV_RETURN_TO_LAUNCH:
        p1 = p2 = p3 = p4 = 0.0
    elif cmd == C.MAV_CMD_NAV_LAND:
        p1, p2, p3, p4 = float(min(65535, max(0, int(p1)))), 0.0, 0.0, -1.0 if p4 < 0 else 1.0
    elif cmd == C.MAV_CMD_NAV_TAKEOFF:
        p1, p2, p3, p4 = float(min(65535, max(0, int(p1)))), 0.0, 0.0, 0.0
    elif cmd == C.MAV_CMD_DO_CHANGE_SPEED:
        p1, p2, p3, p4 = float(min(255, max(0, int(p1)))), f32(p2), f32(p3), 0.0
    elif cmd == C.MAV_CMD_DO_JUMP:
        p1, p2, p3, p4 = float(min(65535, max(0, int(p1)))), float(max(-32768, min(32767, int(p2)))), 0.0, 0.0
    if cmd in LOCATION_COMMANDS:
        alt_cm = int(f32(f32(it.z) * 100.0))
        z = f32(alt_cm * f32(0.01))
        frame = 10 if it.frame in TERRAIN_FRAMES else 3 if it.frame in RELATIVE_FRAMES else 0
        x, y = it.x, it.y
    else:
        frame, x, y, z = 0, 0, 0, 0.0
    return Item(it.seq, frame, cmd, 0, 1, p1, p2, p3, p4, x, y, z)


def opaque_id(items: list[Item]) -> int:
    """CRC32 over the plan, 0 replaced by UINT32_MAX (0 means 'not supported')."""
    crc = zlib.crc32(b"".join(i.packed() for i in items)) & 0xFFFFFFFF
    return crc or 0xFFFFFFFF


def statustext(text: str, severity: int = mavlink.MAV_SEVERITY_INFO):
    return mavlink.MAVLink_statustext_message(severity, text.encode()[:50], 0, 0)


class MissionServer:
    def __init__(self, sysid: int, compid: int = 1, *, request_int: bool = False,
                 ardupilot_readback: bool = True, rerequest_ms: int = 1000,
                 upload_timeout_ms: int = 8000, max_items: int = 700, home=None, ack_delay_ms: int = 0,
                 opaque_ids: bool = False):
        self.sysid = sysid
        self.compid = compid
        self.request_int = request_int
        self.ardupilot_readback = ardupilot_readback
        self.rerequest_ms = rerequest_ms
        self.upload_timeout_ms = upload_timeout_ms
        self.max_items = max_items
        self.opaque_ids = opaque_ids
        # ArduPilot 4.6+ defers the final ACK until its plan CRC is ready (~500 ms); 4.5.6 does not.
        self.ack_delay_ms = ack_delay_ms
        self.pending_ack: tuple[tuple[int, int], int] | None = None  # (partner, due_ms)
        self.home = home  # (lat_deg, lon_deg, alt_m_amsl) or None before a fix
        self.items: list[Item] = []
        self.current = 0xFFFF  # the vehicle's current NAV index (NONE = 65535), for `current`
        self.can_clear = lambda: True  # the vehicle refuses while armed and running
        # upload state
        self.receiving = False
        self.partner: tuple[int, int] | None = None
        self.expected = 0
        self.next_seq = 0
        self.last_request_ms = 0
        self.last_item_ms = 0
        self.item_warning_sent = False
        self.request_warning_sent = False
        self.changed = 0  # bumped on every change of the plan (vehicle watches it)
        self.stats = {"requests": 0, "rerequests": 0, "invalid_sequence": 0, "uploads": 0}

    # -- helpers -----------------------------------------------------------------------
    @property
    def opaque_id(self) -> int:
        """The plan's CRC (for logs; on the wire only with `opaque_ids`)."""
        return opaque_id(self.items) if self.items else 0

    @property
    def wire_opaque_id(self) -> int:
        return self.opaque_id if self.opaque_ids else 0

    def _ack(self, to, result, mission_type=MISSION, oid=0):
        return MissionAck(to[0], to[1], result, mission_type, oid)

    def _request(self, seq):
        to = self.partner
        self.stats["requests"] += 1
        if self.request_int:
            return mavlink.MAVLink_mission_request_int_message(to[0], to[1], seq, MISSION)
        return mavlink.MAVLink_mission_request_message(to[0], to[1], seq, MISSION)

    def _changed(self):
        self.changed += 1

    def _truncate(self, n: int):
        if len(self.items) > n:
            self.items = self.items[:n]
            self._changed()

    def _write(self, it: Item):
        if it.seq < len(self.items):
            self.items[it.seq] = it
        else:
            self.items.append(it)
        self._changed()

    def set_home(self, home):
        self.home = home
        if not self.items:
            # AP_Mission writes home to storage index 0 when home is set
            lat, lon, alt = home
            self.items = [Item(0, 0, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, int(round(lat * 1e7)),
                               int(round(lon * 1e7)), float(alt))]
            self._changed()

    def clear(self):
        self.items = []
        self._changed()

    def _start_upload(self, src, count, now_ms):
        self.receiving = True
        self.pending_ack = None
        self.partner = src
        self.expected = count
        self.next_seq = 0
        self.last_request_ms = now_ms
        self.last_item_ms = now_ms
        self.item_warning_sent = False
        self.request_warning_sent = False

    # -- protocol ----------------------------------------------------------------------
    def handle(self, m, now_ms: int) -> list:
        t = m.get_type()
        h = getattr(m, "get_srcSystem", None)
        src = (m.get_srcSystem(), m.get_srcComponent()) if h else (255, 190)
        ts = getattr(m, "target_system", 0)
        if ts not in (0, self.sysid):
            return []
        tc = getattr(m, "target_component", 0)
        if tc not in (0, self.compid, mavlink.MAV_COMP_ID_MISSIONPLANNER):
            return []
        mtype = getattr(m, "mission_type", MISSION)
        if t == "MISSION_COUNT":
            return self._on_count(m, src, mtype, now_ms)
        if t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            return self._on_item(m, src, mtype, now_ms)
        if t == "MISSION_REQUEST_LIST":
            if mtype != MISSION:
                return [self._ack(src, UNSUPPORTED, mtype)]
            if self.receiving:
                return [self._ack(src, DENIED, mtype)]
            return [MissionCount(src[0], src[1], len(self.items), MISSION, self.wire_opaque_id)]
        if t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return self._on_request(m, src, mtype, t == "MISSION_REQUEST_INT")
        if t == "MISSION_CLEAR_ALL":
            if mtype not in (MISSION, mavlink.MAV_MISSION_TYPE_ALL):
                return [self._ack(src, UNSUPPORTED, mtype)]
            if self.receiving or not self.can_clear():
                return [self._ack(src, ERROR, mtype)]
            self.clear()
            return [self._ack(src, ACCEPTED, mtype)]
        return []

    def _on_count(self, m, src, mtype, now_ms):
        if mtype != MISSION:
            return [self._ack(src, UNSUPPORTED, mtype)]
        if self.receiving and src != self.partner:
            return [self._ack(src, DENIED, mtype)]
        count = m.count
        if count > self.max_items:
            return [self._ack(src, NO_SPACE, MISSION), statustext(f"Only {self.max_items} items are supported",
                                                                  mavlink.MAV_SEVERITY_WARNING)]
        self.receiving = False
        self._truncate(count)
        if count == 0:
            self.stats["uploads"] += 1
            return [self._ack(src, ACCEPTED, MISSION, self.wire_opaque_id), statustext("Flight plan received")]
        self._start_upload(src, count, now_ms)
        return [self._request(0)]

    def _on_item(self, m, src, mtype, now_ms):
        if mtype != MISSION:
            return [self._ack(src, UNSUPPORTED, mtype)]
        out = self._item(m, src, now_ms)
        if m.get_type() == "MISSION_ITEM" and not self.item_warning_sent:
            self.item_warning_sent = True
            out.append(statustext("got MISSION_ITEM; GCS should send MISSION_ITEM_INT", mavlink.MAV_SEVERITY_WARNING))
        return out

    def _item(self, m, src, now_ms):
        out = []
        if not self.receiving:
            if self.pending_ack:
                return out  # the deferred final ACK is on its way
            return out + [self._ack(src, ERROR, MISSION)]
        if m.seq != self.next_seq:
            self.stats["invalid_sequence"] += 1
            return out + [self._ack(src, INVALID_SEQUENCE, MISSION)]
        if src != self.partner:
            return out + [self._ack(src, DENIED, MISSION)]
        result = ACCEPTED
        if m.frame not in SUPPORTED_FRAMES:
            result = UNSUPPORTED_FRAME
        elif m.command not in STORED_COMMANDS:
            result = UNSUPPORTED
        if result != ACCEPTED:
            self.receiving = False
            return out + [self._ack(src, result, MISSION)]
        self._write(Item.from_msg(m))
        self.next_seq += 1
        self.last_item_ms = now_ms
        if self.next_seq >= self.expected:
            self.receiving = False
            self.stats["uploads"] += 1
            if self.ack_delay_ms > 0:
                self.pending_ack = (src, now_ms + self.ack_delay_ms)
                return [statustext("Flight plan received")]
            return [self._ack(src, ACCEPTED, MISSION, self.wire_opaque_id), statustext("Flight plan received")]
        self.last_request_ms = now_ms
        return out + [self._request(self.next_seq)]

    def tick(self, now_ms: int) -> list:
        if self.pending_ack and now_ms >= self.pending_ack[1]:
            to, self.pending_ack = self.pending_ack[0], None
            return [self._ack(to, ACCEPTED, MISSION, self.wire_opaque_id)]
        if not self.receiving:
            return []
        if now_ms - self.last_item_ms > self.upload_timeout_ms:
            self.receiving = False
            return [self._ack(self.partner, CANCELLED, MISSION),
                    statustext("Mission upload timeout", mavlink.MAV_SEVERITY_WARNING)]
        if now_ms - self.last_request_ms > self.rerequest_ms:
            self.last_request_ms = now_ms
            self.stats["rerequests"] += 1
            return [self._request(self.next_seq)]
        return []

    def _home_item(self) -> Item:
        lat, lon, alt = self.home if self.home else (0.0, 0.0, 0.0)
        return Item(0, 0, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0,
                    int(round(lat * 1e7)), int(round(lon * 1e7)), f32(int(f32(f32(alt) * 100.0)) * f32(0.01)))

    def readback(self, seq: int) -> Item | None:
        """Item `seq` as a download returns it (None past the end; seq 0 is always home)."""
        if seq >= len(self.items) and seq != 0:
            return None
        if not self.ardupilot_readback:
            return self.items[seq] if seq < len(self.items) else None
        if seq == 0:
            it = self._home_item()
        else:
            it = as_stored(self.items[seq])
        return replace(it, current=1 if it.command == self.current else 0)

    def _on_request(self, m, src, mtype, want_int):
        if mtype != MISSION:
            return [self._ack(src, UNSUPPORTED, mtype)]
        if self.receiving:
            return [self._ack(src, DENIED, mtype)]
        it = self.readback(m.seq)
        if it is None:
            return [MissionCount(src[0], src[1], len(self.items), MISSION, 0), self._ack(src, ERROR, MISSION)]
        if want_int:
            return [it.to_int_msg(*src)]
        out = [it.to_float_msg(*src)]
        if not self.request_warning_sent:
            self.request_warning_sent = True
            out.append(statustext("got MISSION_REQUEST; use MISSION_REQUEST_INT!", mavlink.MAV_SEVERITY_WARNING))
        return out
