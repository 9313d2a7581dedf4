"""The vehicle side of the mission protocol, driven by feeding messages to the sans-IO server."""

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
    assert types(out) == ["MISSION_ACK"]
    assert out[0].type == C.MAV_MISSION_ACCEPTED and out[0].opaque_id == srv.opaque_id != 0
    assert [i.seq for i in srv.items] == [0, 1, 2, 3]
    assert srv.items[1].frame == 6 and srv.items[2].frame == 5
    # the final ACK got lost: the GCS repeats the last item and is ACKed again
    out = g.send(its[3])
    assert types(out) == ["MISSION_ACK"] and out[0].type == C.MAV_MISSION_ACCEPTED
    # a stale duplicate of an earlier item is ignored
    assert g.send(its[1]) == []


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
    assert out[0].type == C.MAV_MISSION_ACCEPTED and len(srv.items) == 3


def test_rerequest_timer_and_upload_timeout():
    srv = mp.MissionServer(1, rerequest_ms=1000, upload_timeout_ms=8000)
    g = Gcs(srv)
    its = items(3)
    g.count(3, now=10_000)
    g.send(its[0], now=10_100)  # -> request 1 at 10_100
    assert srv.tick(11_099) == []
    out = g.w.down(srv.tick(11_100))
    assert types(out) == ["MISSION_REQUEST"] and out[0].seq == 1
    assert srv.tick(11_500) == []
    assert g.w.down(srv.tick(12_100))[0].seq == 1
    assert srv.stats["rerequests"] == 2
    out = g.w.down(srv.tick(18_100))  # 8 s without an item
    assert types(out) == ["MISSION_ACK"] and out[0].type == C.MAV_MISSION_OPERATION_CANCELLED
    assert not srv.receiving and srv.items == []  # old (empty) plan kept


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
    assert out[0].type == C.MAV_MISSION_ACCEPTED and len(srv.items) == 2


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
    assert out[0].type == C.MAV_MISSION_ACCEPTED


def test_download_ardupilot_readback():
    srv = mp.MissionServer(1, home=HOME)
    g = Gcs(srv)
    its = items(4)
    upload(srv, g, its)
    out = g.send(C.MAVLink_mission_request_list_message(1, 1, 0))
    assert types(out) == ["MISSION_COUNT"] and out[0].count == 4 and out[0].opaque_id == srv.opaque_id
    got = [g.send(C.MAVLink_mission_request_int_message(1, 1, s, 0))[0] for s in range(4)]
    assert types(got) == ["MISSION_ITEM_INT"] * 4
    # item 0 reads back as home, frame 0, whatever was uploaded
    assert (got[0].x, got[0].y, got[0].z, got[0].frame) == (-353632620, 1491652370, 584.0, 0)
    # frame 6 -> 3, frame 5 -> 0; positions unchanged
    assert [m.frame for m in got[1:]] == [3, 0, 3]
    assert [(m.x, m.y, m.z) for m in got[1:]] == [(i.x, i.y, i.z) for i in its[1:]]
    assert all(m.target_system == GCS_SYS for m in got)
    # legacy MISSION_REQUEST gets a float MISSION_ITEM
    (m,) = g.send(C.MAVLink_mission_request_message(1, 1, 2, 0))
    assert m.get_type() == "MISSION_ITEM" and abs(m.x - its[2].x / 1e7) < 1e-5  # float32
    # past the end: MISSION_COUNT (to educate the GCS) + INVALID_SEQUENCE
    out = g.send(C.MAVLink_mission_request_int_message(1, 1, 9, 0))
    assert types(out) == ["MISSION_COUNT", "MISSION_ACK"] and out[1].type == C.MAV_MISSION_INVALID_SEQUENCE


def test_download_exact_readback_and_empty_mission():
    srv = mp.MissionServer(1, home=HOME, ardupilot_readback=False)
    g = Gcs(srv)
    assert g.send(C.MAVLink_mission_request_list_message(1, 1, 0))[0].count == 0
    its = items(3)
    upload(srv, g, its)
    got = [g.send(C.MAVLink_mission_request_int_message(1, 1, s, 0))[0] for s in range(3)]
    assert [m.frame for m in got] == [i.frame for i in its]
    assert (got[0].x, got[0].y) == (its[0].x, its[0].y)
    # ArduPilot read-back of an empty vehicle: just home
    srv2 = mp.MissionServer(1, home=HOME)
    assert Gcs(srv2).send(C.MAVLink_mission_request_list_message(1, 1, 0))[0].count == 1


def test_clear_all():
    srv = mp.MissionServer(1, home=HOME)
    g = Gcs(srv)
    upload(srv, g, items(4))
    oid = srv.opaque_id
    out = g.send(C.MAVLink_mission_clear_all_message(1, 1, 0))
    assert types(out) == ["MISSION_ACK"] and out[0].type == C.MAV_MISSION_ACCEPTED
    assert len(srv.items) == 1 and srv.opaque_id != oid  # ArduPilot keeps home at 0
    assert g.send(C.MAVLink_mission_request_list_message(1, 1, 0))[0].count == 1
    # MISSION_COUNT 0 also clears
    upload(srv, g, items(3))
    assert g.count(0)[0].type == C.MAV_MISSION_ACCEPTED and len(srv.items) == 1


def test_messages_for_other_systems_are_ignored():
    srv = mp.MissionServer(1)
    g = Gcs(srv)
    assert g.send(C.MAVLink_mission_count_message(7, 1, 3, 0)) == []
    assert g.send(C.MAVLink_mission_count_message(1, 42, 3, 0)) == []
    assert not srv.receiving


def test_deferred_final_ack():
    srv = mp.MissionServer(1, ack_delay_ms=500)
    g = Gcs(srv)
    its = items(2)
    g.count(2, now=1000)
    g.send(its[0], now=1010)
    assert g.send(its[1], now=1020) == []  # complete, ACK deferred
    assert len(srv.items) == 2
    assert g.send(its[1], now=1300) == []  # the GCS repeats the last item: still not ready
    assert srv.tick(1519) == []
    (ack,) = g.w.down(srv.tick(1520))
    assert ack.type == C.MAV_MISSION_ACCEPTED and ack.opaque_id == srv.opaque_id
    assert srv.tick(3000) == []
    assert g.send(its[1], now=3000)[0].type == C.MAV_MISSION_ACCEPTED  # now re-ACKed at once
