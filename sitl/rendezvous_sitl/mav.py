"""pymavlink set-up: MAVLink 2 framing, the `common` dialect, and the MAVLink-2 extension
fields that pymavlink 2.4.50's bundled definitions lack.

pymavlink 2.4.50 (the pinned version) knows MISSION_COUNT as 5 bytes and MISSION_ACK as 4
(no `opaque_id`), and MISSION_CURRENT as 6 bytes (no `mission_id`, `fence_id`,
`rally_points_id`). The CRC_EXTRA does not cover extension fields, so the numbers agree
with current MAVLink (221, 153, 28); only the lengths differ. Incoming frames longer than
pymavlink's struct would be silently truncated and shorter ones (MAVLink 2 trims trailing
zero bytes) are zero-padded. We replace the three classes in the dialect's `mavlink_map`
with full-length versions, so that incoming extensions are decoded and our replies carry
them, at the standard lengths (9, 8, 18) a strict MAVLink 2 parser expects.
"""

from __future__ import annotations

import os
import struct

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

assert float(mavlink.WIRE_PROTOCOL_VERSION) == 2.0


def _make_ext(base, extra_names, extra_types, extra_fmt, defaults):
    """A subclass of generated message class `base` with extra trailing extension fields."""

    names = list(base.fieldnames) + list(extra_names)
    ordered = list(base.ordered_fieldnames) + list(extra_names)
    fmt = base.native_format.decode() + extra_fmt
    nfields = len(names)

    class Ext(base):
        fieldnames = names
        ordered_fieldnames = ordered
        fieldtypes = list(base.fieldtypes) + list(extra_types)
        native_format = bytearray(fmt.encode())
        orders = [ordered.index(n) for n in names]
        lengths = [1] * nfields
        array_lengths = [0] * nfields
        unpacker = struct.Struct(fmt)

        def __init__(self, *args, **kwargs):
            # Positional args arrive in `fieldnames` order (that is how decode() calls us).
            vals = dict(zip(names, args))
            vals.update(kwargs)
            for n, d in defaults.items():
                vals.setdefault(n, d)
            base_kwargs = {n: vals[n] for n in base.fieldnames if n in vals}
            base.__init__(self, **base_kwargs)
            self._fieldnames = names
            for n in extra_names:
                setattr(self, n, vals.get(n, 0))

        def pack(self, mav, force_mavlink1=False):
            payload = self.unpacker.pack(*[getattr(self, n) for n in ordered])
            return self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)

    Ext.__name__ = base.__name__ + "_ext"
    return Ext


MissionCount = _make_ext(mavlink.MAVLink_mission_count_message, ["opaque_id"], ["uint32_t"], "I", {"mission_type": 0})
MissionAck = _make_ext(mavlink.MAVLink_mission_ack_message, ["opaque_id"], ["uint32_t"], "I", {"mission_type": 0})
MissionCurrent = _make_ext(
    mavlink.MAVLink_mission_current_message,
    ["mission_id", "fence_id", "rally_points_id"],
    ["uint32_t"] * 3,
    "III",
    {"total": 0, "mission_state": 0, "mission_mode": 0},
)

for _cls in (MissionCount, MissionAck, MissionCurrent):
    mavlink.mavlink_map[_cls.id] = _cls

# Standard wire facts (current MAVLink common.xml) for the messages this stub sends:
# id -> (crc_extra, full payload length). Tests check our frames against these.
WIRE = {
    0: (50, 9), 1: (124, 43), 22: (220, 25), 24: (24, 52), 30: (39, 28), 33: (104, 28),
    39: (254, 38), 40: (230, 5), 42: (28, 18), 44: (221, 9), 46: (11, 2), 47: (153, 8),
    51: (196, 5), 73: (38, 38), 74: (20, 20), 77: (143, 10), 87: (150, 51), 242: (104, 60),
    148: (178, 78), 244: (95, 6), 245: (130, 2), 251: (170, 18), 253: (83, 54),
}


class Codec:
    """Encodes messages as MAVLink 2 frames from (sysid, compid) and decodes a byte stream."""

    def __init__(self, sysid: int, compid: int = 1):
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.bad = 0

    def encode(self, msg) -> bytes:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.mav.total_packets_sent += 1
        self.mav.total_bytes_sent += len(buf)
        return buf

    def decode(self, data: bytes) -> list:
        out = []
        try:
            msgs = self.mav.parse_buffer(data) or []
        except mavlink.MAVError:
            self.bad += 1
            return out
        for m in msgs:
            if m.get_type() == "BAD_DATA" or isinstance(m, mavlink.MAVLink_bad_data):
                self.bad += 1
                continue
            out.append(m)
        return out
