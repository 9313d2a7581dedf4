"""Vehicle side of the MAVLink mission protocol, sans-IO, behaving like ArduPlane.

`MissionServer.handle(msg, now_ms)` and `MissionServer.tick(now_ms)` return the messages to
send (pymavlink message objects); nothing here touches a socket or a clock, so tests drive
it by feeding messages directly. The vehicle reads the stored plan from `.items`.

ArduPlane behaviour emulated (see the project's design note, section 8):
- upload: the vehicle requests each item with the legacy MISSION_REQUEST (or
  MISSION_REQUEST_INT with `request_int=True`), re-requests the expected item after
  `rerequest_ms` without it, cancels after `upload_timeout_ms` (MISSION_ACK
  OPERATION_CANCELLED); a wrong-seq item gets MISSION_ACK INVALID_SEQUENCE and the upload
  goes on; MISSION_COUNT from the same partner restarts it, from another is DENIED; the
  last item repeated after the final ACK is ACKed again.
- download: MISSION_REQUEST_LIST -> MISSION_COUNT(opaque_id); MISSION_REQUEST_INT ->
  MISSION_ITEM_INT, MISSION_REQUEST -> MISSION_ITEM (float). With `ardupilot_readback`
  frames come back as their non-INT numbers (6 -> 3, 5 -> 0, 11 -> 10) and item 0 is the
  home position; a request past the end gets MISSION_COUNT + ACK INVALID_SEQUENCE.
- the plan is replaced only when the upload completes (ArduPilot writes items as they
  arrive; the difference only shows after a failed upload).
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
READBACK_FRAME = {5: 0, 6: 3, 11: 10}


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


def opaque_id(items: list[Item]) -> int:
    """CRC32 over the plan, 0 replaced by UINT32_MAX (0 means 'not supported')."""
    crc = zlib.crc32(b"".join(i.packed() for i in items)) & 0xFFFFFFFF
    return crc or 0xFFFFFFFF


class MissionServer:
    def __init__(self, sysid: int, compid: int = 1, *, request_int: bool = False,
                 ardupilot_readback: bool = True, rerequest_ms: int = 1000,
                 upload_timeout_ms: int = 8000, max_items: int = 700, home=None, ack_delay_ms: int = 0):
        self.sysid = sysid
        self.compid = compid
        self.request_int = request_int
        self.ardupilot_readback = ardupilot_readback
        self.rerequest_ms = rerequest_ms
        self.upload_timeout_ms = upload_timeout_ms
        self.max_items = max_items
        # Recent ArduPilot defers the final ACK until its plan CRC is ready (~500 ms).
        self.ack_delay_ms = ack_delay_ms
        self.pending_ack: tuple[tuple[int, int], int] | None = None  # (partner, due_ms)
        self.home = home  # (lat_deg, lon_deg, alt_m_amsl) or None before a fix
        self.items: list[Item] = []
        self._oid = 0
        self.current = 0  # mirrored by the vehicle for download's `current` flag
        # upload state
        self.receiving = False
        self.partner: tuple[int, int] | None = None
        self.expected = 0
        self.next_seq = 0
        self.buffer: list[Item] = []
        self.last_request_ms = 0
        self.last_item_ms = 0
        self.last_upload: tuple[tuple[int, int], int] | None = None  # (partner, count)
        self.changed = 0  # bumped on every change of the plan (vehicle watches it)
        self.stats = {"requests": 0, "rerequests": 0, "invalid_sequence": 0, "uploads": 0}

    # -- helpers -----------------------------------------------------------------------
    @property
    def opaque_id(self) -> int:
        return self._oid

    def _ack(self, to, result, mission_type=MISSION, oid=0):
        return MissionAck(to[0], to[1], result, mission_type, oid)

    def _request(self, seq):
        to = self.partner
        self.stats["requests"] += 1
        if self.request_int:
            return mavlink.MAVLink_mission_request_int_message(to[0], to[1], seq, MISSION)
        return mavlink.MAVLink_mission_request_message(to[0], to[1], seq, MISSION)

    def _commit(self, items: list[Item]):
        self.items = items
        self._oid = opaque_id(items) if items else 0
        self.changed += 1

    def set_home(self, home):
        self.home = home

    def clear(self):
        home = self.items[:1] if (self.ardupilot_readback and self.items) else []
        self._commit(home)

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
                return [MissionCount(src[0], src[1], 0, mtype, 0)]
            return [MissionCount(src[0], src[1], len(self._readback()), MISSION, self.opaque_id)]
        if t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return self._on_request(m, src, mtype, t == "MISSION_REQUEST_INT")
        if t == "MISSION_CLEAR_ALL":
            if mtype in (MISSION, mavlink.MAV_MISSION_TYPE_ALL):
                if self.receiving and src != self.partner:
                    return [self._ack(src, DENIED, mtype)]
                self.receiving = False
                self.clear()
            return [self._ack(src, ACCEPTED, mtype, self.opaque_id)]
        return []

    def _on_count(self, m, src, mtype, now_ms):
        if mtype != MISSION:
            return [self._ack(src, UNSUPPORTED, mtype)]
        if self.receiving and src != self.partner:
            return [self._ack(src, DENIED, mtype)]
        count = m.count
        if count == 0:
            self.receiving = False
            self.clear()
            return [self._ack(src, ACCEPTED, MISSION, self.opaque_id)]
        if count > self.max_items:
            self.receiving = False
            return [self._ack(src, NO_SPACE, MISSION)]
        self.receiving = True
        self.pending_ack = None
        self.partner = src
        self.expected = count
        self.next_seq = 0
        self.buffer = []
        self.last_request_ms = now_ms
        self.last_item_ms = now_ms
        self.last_upload = None
        return [self._request(0)]

    def _on_item(self, m, src, mtype, now_ms):
        if mtype != MISSION:
            return [self._ack(src, UNSUPPORTED, mtype)]
        if not self.receiving:
            # The final ACK may have been lost: the GCS repeats the last item; ACK again.
            if self.last_upload and self.last_upload[0] == src and m.seq == self.last_upload[1] - 1:
                if self.pending_ack:
                    return []  # not ready yet: the deferred ACK will come
                return [self._ack(src, ACCEPTED, MISSION, self.opaque_id)]
            return []  # stale duplicate of an earlier item: ignore
        if src != self.partner:
            return [self._ack(src, DENIED, MISSION)]
        if m.seq != self.next_seq:
            self.stats["invalid_sequence"] += 1
            return [self._ack(src, INVALID_SEQUENCE, MISSION)]
        if m.frame not in SUPPORTED_FRAMES:
            self.receiving = False
            return [self._ack(src, UNSUPPORTED_FRAME, MISSION)]
        self.buffer.append(Item.from_msg(m))
        self.next_seq += 1
        self.last_item_ms = now_ms
        if self.next_seq >= self.expected:
            self.receiving = False
            self._commit(self.buffer)
            self.buffer = []
            self.stats["uploads"] += 1
            self.last_upload = (src, self.expected)
            if self.ack_delay_ms > 0:
                self.pending_ack = (src, now_ms + self.ack_delay_ms)
                return []
            return [self._ack(src, ACCEPTED, MISSION, self.opaque_id)]
        self.last_request_ms = now_ms
        return [self._request(self.next_seq)]

    def tick(self, now_ms: int) -> list:
        if self.pending_ack and now_ms >= self.pending_ack[1]:
            to, self.pending_ack = self.pending_ack[0], None
            return [self._ack(to, ACCEPTED, MISSION, self.opaque_id)]
        if not self.receiving:
            return []
        if now_ms - self.last_item_ms >= self.upload_timeout_ms:
            self.receiving = False
            return [self._ack(self.partner, CANCELLED, MISSION)]
        if now_ms - self.last_request_ms >= self.rerequest_ms:
            self.last_request_ms = now_ms
            self.stats["rerequests"] += 1
            return [self._request(self.next_seq)]
        return []

    def _readback(self) -> list[Item]:
        items = list(self.items)
        if not self.ardupilot_readback:
            return items
        if not items:
            items = [Item(0, 0, mavlink.MAV_CMD_NAV_WAYPOINT)]
        out = []
        for it in items:
            if it.seq == 0:
                lat, lon, alt = self.home if self.home else (0.0, 0.0, 0.0)
                it = Item(0, 0, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0,
                          int(round(lat * 1e7)), int(round(lon * 1e7)), float(alt))
            else:
                it = replace(it, frame=READBACK_FRAME.get(it.frame, it.frame))
            out.append(it)
        return out

    def _on_request(self, m, src, mtype, want_int):
        if mtype != MISSION:
            return [self._ack(src, UNSUPPORTED, mtype)]
        items = self._readback()
        if m.seq >= len(items):
            return [MissionCount(src[0], src[1], len(items), MISSION, self.opaque_id),
                    self._ack(src, INVALID_SEQUENCE, MISSION)]
        it = replace(items[m.seq], current=1 if m.seq == self.current else 0)
        return [it.to_int_msg(*src) if want_int else it.to_float_msg(*src)]
