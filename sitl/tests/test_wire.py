"""Wire format: our frames pass a strict, independent MAVLink 2 parser; frames from a Rust
`mavlink` GCS (with MAVLink-2 extension fields, trimmed zero tails) parse."""

import struct

from conftest import Wire, item_int

from rendezvous_sitl.mav import WIRE, Codec, MissionAck, MissionCount, MissionCurrent, mavlink as C
from rendezvous_sitl.vehicle import AUTO, Config, Vehicle


def x25(data: bytes) -> int:
    crc = 0xFFFF
    for b in data:
        tmp = b ^ (crc & 0xFF)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


def strict_parse(frame: bytes):
    """(msgid, sysid, compid, payload zero-extended to full length), or raise."""
    assert frame[0] == 0xFD, "not MAVLink 2"
    plen, incompat, compat, seq, sysid, compid = frame[1:7]
    msgid = frame[7] | frame[8] << 8 | frame[9] << 16
    assert incompat == 0 and compat == 0
    assert len(frame) == 10 + plen + 2, "length field disagrees with frame"
    crc_extra, full = WIRE[msgid]
    assert 1 <= plen <= full, f"payload {plen} longer than {full} for msg {msgid}"
    assert plen == 1 or frame[10 + plen - 1] != 0, "MAVLink 2 payloads are trimmed of trailing zeros"
    crc = x25(frame[1:10 + plen] + bytes([crc_extra]))
    assert struct.unpack("<H", frame[-2:])[0] == crc, f"bad CRC for msg {msgid}"
    return msgid, sysid, compid, frame[10:10 + plen] + bytes(full - plen)


def frame(msgid, payload: bytes, sysid=255, compid=190, seq=0, trim=True):
    """An independent MAVLink 2 encoder (like the Rust crate's)."""
    crc_extra = {44: 221, 47: 153, 43: 132, 51: 196, 73: 38, 76: 152}[msgid]
    if trim:
        payload = payload.rstrip(b"\0") or b"\0"
    hdr = bytes([0xFD, len(payload), 0, 0, seq, sysid, compid, msgid & 0xFF, (msgid >> 8) & 0xFF, msgid >> 16])
    crc = x25(hdr[1:] + payload + bytes([crc_extra]))
    return hdr + payload + struct.pack("<H", crc)


def test_extension_classes_match_the_standard():
    assert (MissionCount.crc_extra, MissionCount.unpacker.size) == WIRE[44]
    assert (MissionAck.crc_extra, MissionAck.unpacker.size) == WIRE[47]
    assert (MissionCurrent.crc_extra, MissionCurrent.unpacker.size) == WIRE[42]
    codec = Codec(3)
    msgid, sysid, compid, p = strict_parse(codec.encode(MissionAck(255, 190, 13, 0, 0xDEADBEEF)))
    assert (msgid, sysid, compid) == (47, 3, 1)
    assert struct.unpack("<BBBBI", p) == (255, 190, 13, 0, 0xDEADBEEF)
    _, _, _, p = strict_parse(codec.encode(MissionCount(255, 190, 7, 0, 0x01020304)))
    assert struct.unpack("<HBBBI", p) == (7, 255, 190, 0, 0x01020304)
    _, _, _, p = strict_parse(codec.encode(MissionCurrent(4, 9, 3, 1, 77, 0, 0)))
    assert struct.unpack("<HHBBIII", p) == (4, 9, 3, 1, 77, 0, 0)


def test_inbound_frames_with_extensions_and_trimmed_tails():
    codec = Codec(1)
    # MISSION_COUNT with mission_type and opaque_id (9 bytes), as from mavlink 0.21
    (m,) = codec.decode(frame(44, struct.pack("<HBBBI", 12, 1, 1, 0, 0xCAFEF00D)))
    assert m.get_type() == "MISSION_COUNT" and m.count == 12 and m.opaque_id == 0xCAFEF00D
    assert (m.get_srcSystem(), m.get_srcComponent()) == (255, 190)
    # trimmed: target_component 0 and all extensions zero -> 3 bytes on the wire
    f = frame(44, struct.pack("<HBBBI", 5, 1, 0, 0, 0))
    assert f[1] == 3
    (m,) = codec.decode(f)
    assert (m.count, m.target_system, m.target_component, m.mission_type, m.opaque_id) == (5, 1, 0, 0, 0)
    # MISSION_ACK 8 bytes from a GCS (download done)
    (m,) = codec.decode(frame(47, struct.pack("<BBBBI", 1, 1, 0, 0, 0x11223344)))
    assert m.type == 0 and m.opaque_id == 0x11223344
    # MISSION_ITEM_INT with mission_type extension and a trimmed tail (z = 0, mission_type 0)
    p = struct.pack("<ffffiifHHBBBBBB", 0, 5.0, 0, 0, -353600000, 1491600000, 0.0, 1, 16, 1, 1, 6, 0, 1, 0)
    (m,) = codec.decode(frame(73, p))
    assert (m.seq, m.command, m.frame, m.x, m.param2, m.z) == (1, 16, 6, -353600000, 5.0, 0.0)
    # a frame with a bad CRC is counted and dropped, the stream goes on
    bad = bytearray(frame(43, struct.pack("<BBB", 1, 1, 0)))
    bad[-1] ^= 0xFF
    assert codec.decode(bytes(bad)) == [] and codec.bad == 1
    (m,) = codec.decode(frame(43, struct.pack("<BBB", 1, 1, 0)))
    assert m.get_type() == "MISSION_REQUEST_LIST"


def test_everything_the_vehicle_sends_passes_a_strict_parser():
    veh = Vehicle(Config(sysid=7, start=(0, 0, 100), gps_delay_s=0.1))
    w = Wire(sysid=7)
    o = veh.origin
    its = [item_int(0, o.lat, o.lon, 0, frame=0, target=7)]
    for i in range(1, 4):
        lat, lon, _ = o.enu_to_geodetic(0, 300 * i, 100)
        its.append(item_int(i, lat, lon, 100.0, target=7))
    its.append(item_int(4, 0, 0, 0, command=178, frame=2, p2=22.0, target=7))
    seen = set()
    frames = []

    def pump(msgs):
        for m in msgs:
            frames.append(veh_codec.encode(m))

    veh_codec = Codec(7)
    veh.handle(w.up(C.MAVLink_mission_count_message(7, 1, len(its), 0)), 0)
    for _ in range(10):
        out = veh.drain()
        pump(out)
        for m in out:
            if m.get_type() == "MISSION_REQUEST":
                veh.handle(w.up(its[m.seq]), 0)
    veh.handle(w.up(C.MAVLink_mission_request_list_message(7, 1, 0)), 0)
    veh.handle(w.up(C.MAVLink_mission_request_int_message(7, 1, 1, 0)), 0)
    veh.handle(w.up(C.MAVLink_mission_request_message(7, 1, 2, 0)), 0)
    veh.handle(w.up(C.MAVLink_param_request_list_message(7, 1)), 0)
    veh.handle(w.up(C.MAVLink_command_long_message(7, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)), 0)
    veh.handle(w.up(C.MAVLink_command_long_message(7, 1, 512, 0, 245, 0, 0, 0, 0, 0, 0)), 0)
    veh.handle(w.up(C.MAVLink_command_long_message(7, 1, 510, 0, 33, 0, 0, 0, 0, 0, 0)), 0)
    for _ in range(20):
        veh.step(0.02)
    veh.handle(w.up(C.MAVLink_command_long_message(7, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)), 0)
    veh.handle(w.up(C.MAVLink_command_long_message(7, 1, 176, 0, 1, AUTO, 0, 0, 0, 0, 0)), 0)
    for _ in range(3000):
        veh.step(0.02)
        pump(veh.drain())
    pump(veh.drain())
    for f in frames:
        msgid, sysid, compid, _ = strict_parse(f)
        assert (sysid, compid) == (7, 1)
        seen.add(msgid)
    # every kind the stub emits was exercised
    assert {0, 1, 22, 24, 30, 33, 39, 40, 42, 44, 46, 47, 73, 74, 77, 87, 148, 242, 244, 245, 253} <= seen, seen


# Frames written by the Rust `mavlink` 0.21.0 crate (dialect common, write_v2_msg, from
# 255/190): MISSION_COUNT with opaque_id, a trimmed MISSION_COUNT, MISSION_ITEM_INT (z = 0,
# trimmed), MISSION_ACK with opaque_id, MISSION_REQUEST_LIST, MISSION_REQUEST_INT,
# MISSION_CLEAR_ALL(ALL), MISSION_SET_CURRENT, COMMAND_LONG(224), HEARTBEAT.
RUST_FRAMES = """
fd09000009ffbe2c0000050001010078563412df1c
fd03000009ffbe2c0000030001df32
fd25000009ffbe49000000000000000080400000000000000000007eecea8002e8580000000001001000010106000107a9
fd08000009ffbe2f000001010000bebafecae94c
fd02000009ffbe2b000001019fa2
fd04000009ffbe33000002000101f2c9
fd03000009ffbe2d00000101ff964e
fd04000009ffbe29000003000101d8e5
fd20000009ffbe4c00000000803f000000000000000000000000000000000000000000000000e00001016a4a
fd09000009ffbe000000000000000608800003e6d8
""".split()


def test_frames_written_by_rust_mavlink_parse():
    codec = Codec(1)
    msgs = [m for f in RUST_FRAMES for m in codec.decode(bytes.fromhex(f))]
    assert codec.bad == 0
    assert [m.get_type() for m in msgs] == [
        "MISSION_COUNT", "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ACK", "MISSION_REQUEST_LIST",
        "MISSION_REQUEST_INT", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT", "COMMAND_LONG", "HEARTBEAT"]
    assert (msgs[0].count, msgs[0].opaque_id) == (5, 0x12345678)
    assert (msgs[1].count, msgs[1].target_component, msgs[1].opaque_id) == (3, 0, 0)
    it = msgs[2]
    assert (it.seq, it.frame, it.command, it.x, it.y, it.z, it.param2) == (1, 6, 16, -353600000, 1491600000, 0.0, 4.0)
    assert (msgs[3].type, msgs[3].opaque_id) == (0, 0xCAFEBABE)
    assert msgs[6].mission_type == 255
    assert (msgs[8].command, msgs[8].param1) == (224, 1.0)
    assert all((m.get_srcSystem(), m.get_srcComponent()) == (255, 190) for m in msgs)
