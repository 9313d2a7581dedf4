"""The vehicle side of the mission protocol, driven by feeding messages to the sans-IO server.

What it must do is ArduPlane 4.5.6's (see mission.py and the conformance transcript)."""

from conftest import GCS_COMP, GCS_SYS, Wire, item_int

from rendezvous_sitl import mission as mp
from rendezvous_sitl.mav import Codec, mavlink as C

HOME = (-35.363262, 149.165237, 584.0)


def items(n=4):
    out = [item_int(0, -35.36, 149.16, 0.0, frame=0)]
    for i in range(1, n):
        out.append(item_int(i, -35.36 + 0.001 * i, 149.16, 100.0 + i, frame=6 if i % 2 else 5, p2=5.0))
    return out


def types(msgs):
    return [m.get_type() for m in msgs]


class Gcs:
    def __init__(self, srv, sysid=GCS_SYS, comp=GCS_COMP):
        self.srv = srv
        self.w = Wire()
        self.w.gcs = Codec(sysid, comp)

    def send(self, msg, now=0):
        return self.w.down(self.srv.handle(self.w.up(msg), now))

    def count(self, n, now=0, mission_type=0):
        return self.send(C.MAVLink_mission_count_message(1, 1, n, mission_type), now)


def acks(msgs):
    return [m for m in msgs if m.get_type() == "MISSION_ACK"]


def texts(msgs):
    return [m.text.decode() if isinstance(m.text, bytes) else m.text for m in msgs if m.get_type() == "STATUSTEXT"]


def test_upload_with_legacy_requests_and_final_ack():
    srv = mp.MissionServer(1, home=HOME)
    g = Gcs(srv)
    its = items(4)
    out = g.count(4)
    assert types(out) == ["MISSION_REQUEST"] and out[0].seq == 0
    assert (out[0].target_system, out[0].target_component) == (GCS_SYS, GCS_COMP)
    for i in range(4):
        out = g.send(its[i])
        if i < 3:
            assert types(out) == ["MISSION_REQUEST"] and out[0].seq == i + 1
    # the final ACK at once, then the text; 4.5.6 has no opaque_id (0)
    assert types(out) == ["MISSION_ACK", "STATUSTEXT"] and texts(out) == ["Flight plan received"]
    assert out[0].type == C.MAV_MISSION_ACCEPTED and out[0].opaque_id == 0
    assert [i.seq for i in srv.items] == [0, 1, 2, 3]
    assert srv.items[1].frame == 6 and srv.items[2].frame == 5
    # the final ACK got lost and the GCS repeats the last item: no upload runs, so ERROR
    out = g.send(its[3])
    assert types(out) == ["MISSION_ACK"] and out[0].type == C.MAV_MISSION_ERROR
    assert g.send(its[1])[0].type == C.MAV_MISSION_ERROR
    # a plan CRC as opaque_id only when asked for (ArduPilot 4.6+)
    srv2 = mp.MissionServer(1, home=HOME, opaque_ids=True)
    upload(srv2, Gcs(srv2), its)
    assert srv2.wire_opaque_id == srv2.opaque_id != 0


def test_items_are_stored_as_they_arrive_and_count_truncates():
    srv = mp.MissionServer(1, home=HOME)
    g = Gcs(srv)
    upload(srv, g, items(5))
    g.count(3)  # truncates the stored plan to the new count at once
    assert len(srv.items) == 3
    new = items(3)
    new[1] = item_int(1, -35.0, 149.0, 55.0)
    g.send(new[0])
    g.send(new[1])  # written as it arrives, before the upload completes
    assert srv.receiving and srv.items[1].x == -350000000
    # a download is refused while the upload runs
    assert acks(g.send(C.MAVLink_mission_request_list_message(1, 1, 0)))[0].type == C.MAV_MISSION_DENIED
    assert acks(g.send(C.MAVLink_mission_request_int_message(1, 1, 0, 0)))[0].type == C.MAV_MISSION_DENIED
    # a command AP_Mission does not store (SPLINE_WAYPOINT on Plane) ends it: a mix stays
    bad = item_int(2, -35.0, 149.0, 50.0, command=C.MAV_CMD_NAV_SPLINE_WAYPOINT)
    assert acks(g.send(bad))[0].type == C.MAV_MISSION_UNSUPPORTED and not srv.receiving
    assert len(srv.items) == 3 and srv.items[1].x == -350000000 and srv.items[2].x == items(5)[2].x


def test_float_items_and_requests_get_a_warning_once():
    srv = mp.MissionServer(1, home=HOME)
    g = Gcs(srv)
    g.count(2)
    fl = [C.MAVLink_mission_item_message(1, 1, i, 0, 16, 0, 1, 0, 0, 0, 0, -35.36, 149.16, 584.0, 0) for i in range(2)]
    out = g.send(fl[0])
    assert texts(out) == ["got MISSION_ITEM; GCS should send MISSION_ITEM_INT"]
    out = g.send(fl[1])
    assert acks(out)[0].type == C.MAV_MISSION_ACCEPTED and "got MISSION_ITEM" not in " ".join(texts(out))
    out = g.send(C.MAVLink_mission_request_message(1, 1, 1, 0))
    assert types(out) == ["MISSION_ITEM", "STATUSTEXT"] and texts(out) == ["got MISSION_REQUEST; use MISSION_REQUEST_INT!"]
    assert types(g.send(C.MAVLink_mission_request_message(1, 1, 1, 0))) == ["MISSION_ITEM"]


def test_request_int_option():
    srv = mp.MissionServer(1, request_int=True)
    out = Gcs(srv).count(2)
    assert types(out) == ["MISSION_REQUEST_INT"] and out[0].seq == 0


def test_wrong_seq_gets_invalid_sequence_and_upload_goes_on():
    srv = mp.MissionServer(1)
    g = Gcs(srv)
    its = items(3)
    g.count(3)
    g.send(its[0])
    out = g.send(its[2])  # skipped item 1
    assert types(out) == ["MISSION_ACK"] and out[0].type == C.MAV_MISSION_INVALID_SEQUENCE
    out = g.send(its[0])  # duplicate of an old one
    assert out[0].type == C.MAV_MISSION_INVALID_SEQUENCE
    assert srv.receiving
    out = g.send(its[1])
    assert types(out) == ["MISSION_REQUEST"] and out[0].seq == 2
    out = g.send(its[2])
    assert acks(out)[0].type == C.MAV_MISSION_ACCEPTED and len(srv.items) == 3


def test_rerequest_timer_and_upload_timeout():
    # ArduPilot: re-request when more than 1000 ms passed since the last request, cancel
    # more than 8000 ms after the last item (the vehicle's clock: simulated in SITL)
    srv = mp.MissionServer(1, rerequest_ms=1000, upload_timeout_ms=8000)
    g = Gcs(srv)
    its = items(3)
    g.count(3, now=10_000)
    g.send(its[0], now=10_100)  # -> request 1 at 10_100
    assert srv.tick(11_100) == []
    out = g.w.down(srv.tick(11_101))
    assert types(out) == ["MISSION_REQUEST"] and out[0].seq == 1
    assert srv.tick(11_500) == []
    assert g.w.down(srv.tick(12_102))[0].seq == 1
    assert srv.stats["rerequests"] == 2
    assert not acks(g.w.down(srv.tick(18_100)))
    out = g.w.down(srv.tick(18_101))  # more than 8 s without an item
    assert types(out) == ["MISSION_ACK", "STATUSTEXT"] and out[0].type == C.MAV_MISSION_OPERATION_CANCELLED
    assert texts(out) == ["Mission upload timeout"]
    assert not srv.receiving and len(srv.items) == 1  # item 0 was written, like ArduPilot


def test_count_restarts_upload_and_other_partner_is_denied():
    srv = mp.MissionServer(1)
    g = Gcs(srv)
    its = items(3)
    g.count(3)
    g.send(its[0])
    g.send(its[1])
    other = Gcs(srv, sysid=254)
    out = other.count(2)
    assert out[0].get_type() == "MISSION_ACK" and out[0].type == C.MAV_MISSION_DENIED
    out = other.send(its[2])
    assert out[0].type == C.MAV_MISSION_DENIED
    out = g.count(2)  # same partner: restart
    assert types(out) == ["MISSION_REQUEST"] and out[0].seq == 0
    g.send(its[0])
    out = g.send(its[1])
    assert acks(out)[0].type == C.MAV_MISSION_ACCEPTED and len(srv.items) == 2


def test_fence_and_rally_unsupported_and_no_space():
    srv = mp.MissionServer(1, max_items=10)
    g = Gcs(srv)
    out = g.count(3, mission_type=C.MAV_MISSION_TYPE_FENCE)
    assert out[0].type == C.MAV_MISSION_UNSUPPORTED and out[0].mission_type == C.MAV_MISSION_TYPE_FENCE
    assert g.count(11)[0].type == C.MAV_MISSION_NO_SPACE


def upload(srv, g, its):
    g.count(len(its))
    for it in its:
        out = g.send(it)
    assert acks(out)[0].type == C.MAV_MISSION_ACCEPTED


def test_download_ardupilot_readback():
    srv = mp.MissionServer(1, home=HOME)
    g = Gcs(srv)
    its = items(4)
    its.append(item_int(4, 0, 0, 0.0, command=178, frame=2, p1=0, p2=25.0, p3=-1))
    its.append(item_int(5, -35.3, 149.1, 80.456, command=17, frame=6, p3=-120.7))
    its.append(item_int(6, -35.3, 149.1, 80.0, command=16, frame=6, p1=5.0, p2=300.7, p3=2.0, p4=7.0))
    upload(srv, g, its)
    out = g.send(C.MAVLink_mission_request_list_message(1, 1, 0))
    assert types(out) == ["MISSION_COUNT"] and out[0].count == 7 and out[0].opaque_id == 0
    got = [g.send(C.MAVLink_mission_request_int_message(1, 1, s, 0))[0] for s in range(7)]
    assert types(got) == ["MISSION_ITEM_INT"] * 7
    # item 0 reads back as home, frame 0, whatever was uploaded
    assert (got[0].x, got[0].y, got[0].z, got[0].frame) == (-353632620, 1491652370, 584.0, 0)
    # frame 6 -> 3, frame 5 -> 0; positions unchanged; altitudes to the centimetre
    assert [m.frame for m in got[1:4]] == [3, 0, 3]
    assert [(m.x, m.y) for m in got[1:4]] == [(i.x, i.y) for i in its[1:4]]
    assert all(abs(m.z - i.z) < 0.01 for m, i in zip(got[1:4], its[1:4]))
    # DO item: frame 0, no position; loiter radius stored whole; waypoint param1/param4 dropped,
    # radii whole metres up to 255
    assert (got[4].frame, got[4].x, got[4].y, got[4].z, got[4].param2, got[4].param3) == (0, 0, 0, 0.0, 25.0, -1.0)
    assert got[5].param3 == -120.0 and abs(got[5].z - 80.45) < 1e-4 and got[5].frame == 3
    assert (got[6].param1, got[6].param2, got[6].param3, got[6].param4) == (0.0, 255.0, 2.0, 0.0)
    assert all(m.target_system == GCS_SYS for m in got)
    # `current` marks items whose command id equals the current NAV index (ArduPlane 4.5.6)
    srv.current = 16
    assert [g.send(C.MAVLink_mission_request_int_message(1, 1, s, 0))[0].current for s in range(7)] == \
        [1, 1, 1, 1, 0, 0, 1]
    srv.current = 0xFFFF
    # legacy MISSION_REQUEST gets a float MISSION_ITEM
    (m, _) = g.send(C.MAVLink_mission_request_message(1, 1, 2, 0))
    assert m.get_type() == "MISSION_ITEM" and abs(m.x - its[2].x / 1e7) < 1e-5  # float32
    # past the end: MISSION_COUNT (to educate the GCS) + MAV_MISSION_ERROR
    out = g.send(C.MAVLink_mission_request_int_message(1, 1, 9, 0))
    assert types(out) == ["MISSION_COUNT", "MISSION_ACK"] and out[1].type == C.MAV_MISSION_ERROR


def test_download_exact_readback_and_empty_mission():
    srv = mp.MissionServer(1, home=HOME, ardupilot_readback=False)
    g = Gcs(srv)
    assert g.send(C.MAVLink_mission_request_list_message(1, 1, 0))[0].count == 0
    its = items(3)
    upload(srv, g, its)
    got = [g.send(C.MAVLink_mission_request_int_message(1, 1, s, 0))[0] for s in range(3)]
    assert [m.frame for m in got] == [i.frame for i in its]
    assert (got[0].x, got[0].y) == (its[0].x, its[0].y)
    # ArduPilot: home is written to storage when it is set, so an empty vehicle has 1 item
    srv2 = mp.MissionServer(1)
    assert Gcs(srv2).send(C.MAVLink_mission_request_list_message(1, 1, 0))[0].count == 0
    srv2.set_home(HOME)
    assert Gcs(srv2).send(C.MAVLink_mission_request_list_message(1, 1, 0))[0].count == 1


def test_clear_all():
    srv = mp.MissionServer(1, home=HOME)
    g = Gcs(srv)
    upload(srv, g, items(4))
    out = g.send(C.MAVLink_mission_clear_all_message(1, 1, 0))
    assert types(out) == ["MISSION_ACK"] and out[0].type == C.MAV_MISSION_ACCEPTED
    assert srv.items == []  # not even home: ArduPlane reports a count of 0
    assert g.send(C.MAVLink_mission_request_list_message(1, 1, 0))[0].count == 0
    assert g.send(C.MAVLink_mission_request_int_message(1, 1, 0, 0))[0].get_type() == "MISSION_ITEM_INT"  # home
    # MISSION_COUNT 0 also clears
    upload(srv, g, items(3))
    out = g.count(0)
    assert acks(out)[0].type == C.MAV_MISSION_ACCEPTED and srv.items == [] and texts(out) == ["Flight plan received"]
    # refused while an upload runs, and while the vehicle says so (armed with the mission running)
    g.count(2)
    assert g.send(C.MAVLink_mission_clear_all_message(1, 1, 0))[0].type == C.MAV_MISSION_ERROR
    srv.receiving = False
    srv.can_clear = lambda: False
    assert g.send(C.MAVLink_mission_clear_all_message(1, 1, 0))[0].type == C.MAV_MISSION_ERROR


def test_messages_for_other_systems_are_ignored():
    srv = mp.MissionServer(1)
    g = Gcs(srv)
    assert g.send(C.MAVLink_mission_count_message(7, 1, 3, 0)) == []
    assert g.send(C.MAVLink_mission_count_message(1, 42, 3, 0)) == []
    assert not srv.receiving


def test_deferred_final_ack():
    # ArduPilot 4.6+ (not 4.5.6) defers the final ACK while it computes its plan CRC
    srv = mp.MissionServer(1, ack_delay_ms=500, opaque_ids=True)
    g = Gcs(srv)
    its = items(2)
    g.count(2, now=1000)
    g.send(its[0], now=1010)
    assert not acks(g.send(its[1], now=1020))  # complete, ACK deferred
    assert len(srv.items) == 2
    assert g.send(its[1], now=1300) == []  # the GCS repeats the last item: still not ready
    assert srv.tick(1519) == []
    (ack,) = g.w.down(srv.tick(1520))
    assert ack.type == C.MAV_MISSION_ACCEPTED and ack.opaque_id == srv.opaque_id
    assert srv.tick(3000) == []
    assert g.send(its[1], now=3000)[0].type == C.MAV_MISSION_ERROR  # no upload runs any more


def test_as_stored_conversions():
    it = mp.Item(3, 6, 16, 0, 1, 5.0, 20.7, 300.0, 7.0, 1, 2, 100.129)
    st = mp.as_stored(it)
    assert (st.frame, st.param1, st.param2, st.param3, st.param4) == (3, 0.0, 20.0, 255.0, 0.0)
    assert abs(st.z - 100.12) < 1e-4
    st = mp.as_stored(mp.Item(1, 2, 178, 0, 1, 0, 25.0, -1.0, 3.0, 5, 6, 7.0))
    assert (st.frame, st.x, st.y, st.z, st.param4) == (0, 0, 0, 0.0, 0.0)
    st = mp.as_stored(mp.Item(1, 11, 19, 0, 1, 30.6, 0, -50, 2, 5, 6, 7.0))
    assert (st.frame, st.param1, st.param3, st.param4) == (10, 30.0, -1.0, 1.0)
