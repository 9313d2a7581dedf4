"""Commands, modes, start-up behaviour and telemetry of the vehicle: ArduPlane 4.5.6's
(see vehicle.py; the same behaviours against the real binary: test_conformance.py)."""

import math

from conftest import Wire, command, item_int, upload

from rendezvous_sitl.apmodel import ApParams
from rendezvous_sitl.mav import mavlink as C
from rendezvous_sitl.vehicle import AUTO, GUIDED, LOITER, MANUAL, RTL, Config, Vehicle

ARM, SET_MODE, START, SET_CURRENT, SPEED, REQ_MSG, INTERVAL = 400, 176, 300, 224, 178, 512, 511


def make(**kw):
    kw.setdefault("ap", ApParams(AIRSPEED_CRUISE=20.0))  # cruise = the start airspeed, as stub.py does
    return Vehicle(Config(sysid=1, start=(0.0, 0.0, 100.0), airspeed=20.0, gps_delay_s=1.0, **kw)), Wire()


def collect(veh, w, seconds, dt=0.02):
    out = []
    for _ in range(int(round(seconds / dt))):
        veh.step(dt)
        out.extend(w.down(veh.drain()))
    veh.events.clear()
    return out


def simple_mission(veh, n=3, spacing=400.0):
    o = veh.origin
    its = [item_int(0, o.lat, o.lon, 0.0, frame=0)]
    for i in range(1, n + 1):
        lat, lon, h = o.enu_to_geodetic(0.0, spacing * i, 100.0)
        its.append(item_int(i, lat, lon, 100.0, p2=5.0))
    return its


def test_gps_start_up_home_and_arming():
    veh, w = make()
    msgs = collect(veh, w, 0.5)
    gpi = [m for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"]
    gps = [m for m in msgs if m.get_type() == "GPS_RAW_INT"]
    assert gpi and all(m.lat == 0 and m.lon == 0 for m in gpi)  # like ArduPlane before a fix
    assert gps and all(m.fix_type < 3 for m in gps)
    assert not [m for m in msgs if m.get_type() == "HOME_POSITION"]
    # before home: REQUEST_MESSAGE is accepted but nothing comes; arming fails with a text
    veh.handle(w.up(C.MAVLink_command_long_message(1, 1, REQ_MSG, 0, 242, 0, 0, 0, 0, 0, 0)), 0)
    assert [(m.get_type(), m.result) for m in w.down(veh.drain())] == [("COMMAND_ACK", C.MAV_RESULT_ACCEPTED)]
    assert command(veh, w, 410) == C.MAV_RESULT_FAILED  # GET_HOME_POSITION
    veh.handle(w.up(C.MAVLink_command_long_message(1, 1, ARM, 0, 1, 0, 0, 0, 0, 0, 0)), 0)
    out = w.down(veh.drain())
    assert out[0].get_type() == "COMMAND_ACK" and out[0].result == C.MAV_RESULT_FAILED
    assert [(m.severity, m.text[:5]) for m in out[1:]] == [(C.MAV_SEVERITY_CRITICAL, "Arm: ")]
    assert not veh.flying and [m for m in msgs if m.get_type() == "HEARTBEAT"][-1].system_status == C.MAV_STATE_STANDBY
    msgs = collect(veh, w, 1.0)
    assert [m for m in msgs if m.get_type() == "HOME_POSITION"]  # sent once the fix arrives
    gps = [m for m in msgs if m.get_type() == "GPS_RAW_INT"]
    assert gps[-1].fix_type == 3 and gps[-1].lat != 0
    veh.handle(w.up(C.MAVLink_command_long_message(1, 1, REQ_MSG, 0, 33, 0, 0, 0, 0, 0, 0)), 0)
    gpi = [m for m in w.down(veh.drain()) if m.get_type() == "GLOBAL_POSITION_INT"][-1]
    lat, lon, alt = veh.pos_geodetic()
    assert gpi.lat == round(lat * 1e7) and gpi.lon == round(lon * 1e7) and gpi.alt == round(alt * 1000)
    assert gpi.relative_alt == round((alt - veh.home[2]) * 1000)
    assert gpi.time_boot_ms == veh.sim_ms  # simulated time since boot
    veh.handle(w.up(C.MAVLink_command_long_message(1, 1, REQ_MSG, 0, 242, 0, 0, 0, 0, 0, 0)), 0)
    out = w.down(veh.drain())
    assert [m.get_type() for m in out] == ["COMMAND_ACK", "HOME_POSITION"]
    assert out[0].result == 0 and out[1].latitude == round(veh.home[0] * 1e7)
    assert command(veh, w, ARM, 1) == C.MAV_RESULT_ACCEPTED and veh.armed
    assert command(veh, w, ARM, 1) == C.MAV_RESULT_ACCEPTED  # already armed
    assert command(veh, w, ARM, 0.5) == C.MAV_RESULT_UNSUPPORTED  # param1 must be exactly 0 or 1
    # flying: a disarm is refused unless forced (21196)
    assert command(veh, w, ARM, 0) == C.MAV_RESULT_FAILED and veh.armed
    assert command(veh, w, ARM, 0, 21196) == C.MAV_RESULT_ACCEPTED and not veh.armed
    assert command(veh, w, ARM, 0) == C.MAV_RESULT_ACCEPTED  # already disarmed


def test_heartbeat_and_rates():
    veh, w = make()
    msgs = collect(veh, w, 2.9)
    hb = [m for m in msgs if m.get_type() == "HEARTBEAT"]
    assert len(hb) == 3  # 1 Hz in simulated time: t = 0, 1, 2
    assert hb[0].type == C.MAV_TYPE_FIXED_WING and hb[0].autopilot == C.MAV_AUTOPILOT_ARDUPILOTMEGA
    # ArduPlane's base_mode in MANUAL, disarmed: CUSTOM | STABILIZE | MANUAL_INPUT = 81
    assert hb[0].custom_mode == MANUAL and hb[0].base_mode == 81
    # ArduPlane's default streams on a GCS link: every group at 1 Hz
    for t in ("GLOBAL_POSITION_INT", "ATTITUDE", "VFR_HUD", "SYS_STATUS", "MISSION_CURRENT", "GPS_RAW_INT"):
        assert len([m for m in msgs if m.get_type() == t]) == 3, t
    # SET_MESSAGE_INTERVAL: 50 ms, then disable
    assert command(veh, w, INTERVAL, 33, 50_000) == 0
    msgs = collect(veh, w, 1.0)
    assert 19 <= len([m for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"]) <= 21
    assert command(veh, w, INTERVAL, 33, -1) == 0
    assert not [m for m in collect(veh, w, 1.0) if m.get_type() == "GLOBAL_POSITION_INT"]
    assert command(veh, w, INTERVAL, 33, 0) == 0  # back to the default
    assert [m for m in collect(veh, w, 1.0) if m.get_type() == "GLOBAL_POSITION_INT"]
    # an id ArduPlane has no message for: DENIED with a text; one it knows but the stub does not
    # send: accepted
    veh.handle(w.up(C.MAVLink_command_long_message(1, 1, INTERVAL, 0, 9999, 100_000, 0, 0, 0, 0, 0)), 0)
    out = w.down(veh.drain())
    assert out[0].result == C.MAV_RESULT_DENIED and out[1].text == "No ap_message for mavlink id (9999)"
    assert command(veh, w, INTERVAL, 62, 100_000) == C.MAV_RESULT_ACCEPTED
    veh.handle(w.up(C.MAVLink_command_long_message(1, 1, 510, 0, 33, 0, 0, 0, 0, 0, 0)), 0)
    out = w.down(veh.drain())
    assert [m.get_type() for m in out] == ["MESSAGE_INTERVAL", "COMMAND_ACK"] and out[0].interval_us == 1_000_000
    command(veh, w, ARM, 1)
    command(veh, w, SET_MODE, 1, AUTO)  # no mission: complete at once, RTL like ArduPlane
    hb = [m for m in collect(veh, w, 1.0) if m.get_type() == "HEARTBEAT"][-1]
    assert hb.custom_mode == RTL and hb.base_mode & C.MAV_MODE_FLAG_SAFETY_ARMED
    upload(veh, w, simple_mission(veh, 2))
    command(veh, w, SET_MODE, 1, AUTO)
    hb = [m for m in collect(veh, w, 1.0) if m.get_type() == "HEARTBEAT"][-1]
    # ArduPlane never sets AUTO_ENABLED: AUTO armed is CUSTOM | GUIDED | STABILIZE | MANUAL | ARMED
    assert hb.custom_mode == AUTO and hb.base_mode == 217 and hb.system_status == C.MAV_STATE_ACTIVE
    assert command(veh, w, SET_MODE, 1, 99) == C.MAV_RESULT_FAILED
    assert command(veh, w, SET_MODE, 0, AUTO) == C.MAV_RESULT_DENIED  # no custom-mode flag
    veh.handle(w.up(C.MAVLink_set_mode_message(1, 1, LOITER)), 0)
    (ack,) = [m for m in w.down(veh.drain()) if m.get_type() == "COMMAND_ACK"]
    assert (ack.command, ack.result, veh.mode) == (11, C.MAV_RESULT_ACCEPTED, LOITER)


def test_set_current_and_mission_current():
    veh, w = make()
    upload(veh, w, simple_mission(veh, 3))
    collect(veh, w, 1.2)
    assert command(veh, w, SET_CURRENT, 9) == C.MAV_RESULT_DENIED
    veh.handle(w.up(C.MAVLink_command_long_message(1, 1, SET_CURRENT, 0, 2, 0, 0, 0, 0, 0, 0)), 0)
    out = w.down(veh.drain())
    assert [m.get_type() for m in out] == ["COMMAND_ACK", "MISSION_CURRENT"]  # volunteered after the ACK
    cur = out[1]
    assert (cur.seq, cur.total, cur.mission_state, cur.mission_mode) == (2, 3, C.MISSION_STATE_NOT_STARTED, 0)
    assert cur.mission_id == 0  # 4.5.6 has no mission_id
    command(veh, w, ARM, 1)
    command(veh, w, SET_MODE, 1, AUTO)  # resumes at the current item, 2
    assert veh.cur == 2
    msgs = collect(veh, w, 1.0)
    mc = [m for m in msgs if m.get_type() == "MISSION_CURRENT"][-1]
    assert mc.seq == 2 and mc.mission_state == C.MISSION_STATE_ACTIVE and mc.mission_mode == 1
    # MISSION_SET_CURRENT (legacy) too, while flying: the new leg starts from here
    veh.handle(w.up(C.MAVLink_mission_set_current_message(1, 1, 3)), 0)
    assert veh.cur == 3 and any(m.get_type() == "MISSION_CURRENT" and m.seq == 3 for m in w.down(veh.drain()))


def test_mission_start_and_auto_while_in_auto_do_nothing():
    veh, w = make()
    upload(veh, w, simple_mission(veh, 3))
    collect(veh, w, 1.2)
    command(veh, w, ARM, 1)
    assert command(veh, w, START, 0, 0) == 0 and veh.mode == AUTO and veh.cur == 1
    msgs = collect(veh, w, 25)
    assert [m.seq for m in msgs if m.get_type() == "MISSION_ITEM_REACHED"] == [1]
    assert veh.cur == 2
    assert command(veh, w, START, 0, 0) == 0 and veh.cur == 2  # accepted, does nothing
    assert command(veh, w, SET_MODE, 1, AUTO) == 0 and veh.cur == 2
    assert command(veh, w, START, 1, 3) == 0 and veh.cur == 2  # 4.5.6 ignores first/last items
    # a new mission uploaded while in AUTO: the item being flown is the cached old one (800 m
    # north, not the new item 2 at 600 m) until it completes or a set-current
    upload(veh, w, simple_mission(veh, 3, spacing=300.0))
    assert veh.cur == 2 and veh.item_enu(2)[1] == pytest_approx(800.0)
    msgs = []
    while veh.cur == 2 and len(msgs) < 100_000:
        msgs += collect(veh, w, 0.5)
    assert veh.cur == 3 and veh.item_enu(3)[1] == pytest_approx(900.0)  # then the new plan's next item
    assert [m.seq for m in msgs if m.get_type() == "MISSION_ITEM_REACHED"] == [2]


def pytest_approx(v):
    import pytest
    return pytest.approx(v, abs=0.01)


def test_change_speed_command_and_modes():
    veh, w = make()
    collect(veh, w, 1.2)
    # only in AUTO or GUIDED
    assert command(veh, w, SPEED, 0, 24.0, -1) == C.MAV_RESULT_FAILED
    command(veh, w, ARM, 1)
    assert command(veh, w, SET_MODE, 1, GUIDED) == 0
    assert command(veh, w, SPEED, 0, 24.0, -1) == 0
    assert command(veh, w, SPEED, 0, 61.0, -1) == C.MAV_RESULT_FAILED  # above AIRSPEED_MAX: refused
    assert command(veh, w, SPEED, 0, 4.0, -1) == C.MAV_RESULT_FAILED
    collect(veh, w, 20)
    assert abs(veh.ac.eas() - 24.0) < 0.3  # reached at TECS's rate (the sensor's EAS)
    collect(veh, w, 50)
    cx, cy = veh.circle[0], veh.circle[1]
    # ArduPlane loiters at the radius x EAS2TAS^2 plus a radial error of several metres
    r = veh.circle[3] * veh.ac.ap_e2t() ** 2
    assert r - 1.0 < math.hypot(veh.ac.state.x - cx, veh.ac.state.y - cy) < r + 16.0
    assert command(veh, w, SET_MODE, 1, RTL) == 0
    collect(veh, w, 120)
    assert abs(veh.ac.eas() - 20.0) < 0.3  # a mode change resets to cruise (AIRSPEED_CRUISE 20 here)
    r = veh.circle[3] * veh.ac.ap_e2t() ** 2
    assert math.hypot(veh.ac.state.x - veh.home_enu[0], veh.ac.state.y - veh.home_enu[1]) < r + 16.0
    assert command(veh, w, 31000, 0) == C.MAV_RESULT_UNSUPPORTED


def test_reached_reports_sim_time():
    veh, w = make()
    upload(veh, w, simple_mission(veh, 1))
    collect(veh, w, 1.2)
    command(veh, w, ARM, 1)
    command(veh, w, SET_MODE, 1, AUTO)
    msgs = []
    events = []
    for _ in range(2000):
        veh.step(0.02)
        msgs.extend(w.down(veh.drain()))
        events.extend(veh.events)
        veh.events.clear()
    (r,) = [m for m in msgs if m.get_type() == "MISSION_ITEM_REACHED"]
    assert not [m for m in msgs if m.get_type() == "NAMED_VALUE_FLOAT"]  # ArduPlane sends no REACH_T
    (ev,) = [e for e in events if e["event"] == "item_reached"]
    assert r.seq == 1 and ev["seq"] == 1 and ev["sim_time_s"] > 0
    texts = [m.text if isinstance(m.text, str) else m.text.decode() for m in msgs if m.get_type() == "STATUSTEXT"]
    assert any(t.startswith("Reached waypoint #1 dist ") for t in texts), texts


def read(veh, w, name, index=-1):
    veh.handle(w.up(C.MAVLink_param_request_read_message(1, 1, name.encode(), index)), 0)
    return w.down(veh.drain())


def test_params():
    veh, w = make(wp_radius=50.0)
    (pv,) = read(veh, w, "ROLL_LIMIT_DEG")
    assert pv.param_value == 65.0  # ArduPilot SITL's plane.parm (the "ap" model's bank limit)
    assert pv.param_type == C.MAV_PARAM_TYPE_REAL32 and pv.param_index == 65535  # read by name
    for name, value, ptype in [("AIRSPEED_CRUISE", 20.0, 9), ("AIRSPEED_MIN", 10.0, 4), ("AIRSPEED_MAX", 30.0, 4),
                               ("TECS_CLMB_MAX", 5.0, 9), ("TECS_SINK_MAX", 5.0, 9), ("NAVL1_PERIOD", 15.0, 9),
                               ("WP_RADIUS", 50.0, 4), ("SYSID_THISMAV", 1.0, 4)]:
        (pv,) = read(veh, w, name)
        assert (pv.param_value, pv.param_type) == (value, ptype), name
    assert read(veh, w, "MAV_SYSID") == [] and read(veh, w, "NO_SUCH_PARAM") == []  # 4.5.6: silence
    (pv,) = read(veh, w, "WHATEVER", index=1)  # by index the name is ignored
    assert pv.param_index == 1 and pv.param_id == "AIRSPEED_MIN"
    assert read(veh, w, "WP_RADIUS", index=9999) == []
    veh.handle(w.up(C.MAVLink_param_set_message(1, 1, b"WP_RADIUS", 45.7, C.MAV_PARAM_TYPE_INT16)), 0)
    (pv,) = w.down(veh.drain())
    assert (pv.param_value, pv.param_index, veh.cfg.wp_radius) == (45.0, 65535, 45.0)  # an integer parameter
    veh.handle(w.up(C.MAVLink_param_set_message(1, 1, b"NO_SUCH_PARAM", 1.0, 9)), 0)
    assert w.down(veh.drain()) == []
    veh.handle(w.up(C.MAVLink_param_request_list_message(1, 1)), 0)
    assert len(w.down(veh.drain())) == pv.param_count


def test_shared_epoch_start_time():
    veh = Vehicle(Config(sysid=1, gps_delay_s=1.0), t0=100.0)
    w = Wire()
    msgs = collect(veh, w, 0.5)
    assert all(m.time_boot_ms >= 100_000 for m in msgs if m.get_type() == "GLOBAL_POSITION_INT")
    assert not veh.gps_fix  # the fix delay counts from the stub's own start
    collect(veh, w, 0.6)
    assert veh.gps_fix


def test_autopilot_version_on_request():
    veh, w = make()
    veh.handle(w.up(C.MAVLink_command_long_message(1, 1, REQ_MSG, 0, 148, 0, 0, 0, 0, 0, 0)), 0)
    out = w.down(veh.drain())
    assert [m.get_type() for m in out] == ["COMMAND_ACK", "AUTOPILOT_VERSION"]
    assert out[1].flight_sw_version == 0x040506FF and out[1].capabilities == 62319  # ArduPlane 4.5.6
    assert out[1].capabilities & C.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert out[1].capabilities & C.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    assert command(veh, w, REQ_MSG, 9999) == C.MAV_RESULT_FAILED  # no such message
    veh.handle(w.up(C.MAVLink_command_long_message(1, 1, REQ_MSG, 0, 245, 0, 0, 0, 0, 0, 0)), 0)
    out = w.down(veh.drain())
    assert out[1].get_type() == "EXTENDED_SYS_STATE" and out[1].landed_state == C.MAV_LANDED_STATE_ON_GROUND


def test_do_reposition_guided_loiter():
    veh, w = make()
    collect(veh, w, 1.2)
    o = veh.origin
    lat, lon, _ = o.enu_to_geodetic(800.0, 300.0, 0.0)

    def reposition(flags):
        veh.handle(w.up(C.MAVLink_command_int_message(1, 1, C.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, C.MAV_CMD_DO_REPOSITION,
                                                      0, 0, -1, flags, 70.0, 0, round(lat * 1e7), round(lon * 1e7), 150.0)), 0)
        (ack,) = [m for m in w.down(veh.drain()) if m.get_type() == "COMMAND_ACK"]
        return ack.result

    assert reposition(0) == C.MAV_RESULT_FAILED  # not in GUIDED and no change-mode flag
    assert reposition(1) == C.MAV_RESULT_ACCEPTED and veh.mode == GUIDED
    collect(veh, w, 150)
    s = veh.ac.state
    r = 70.0 * veh.ac.ap_e2t() ** 2  # ArduPlane's loiter: EAS2TAS^2-scaled, a radial error outside
    assert r - 1.0 < math.hypot(s.x - 800.0, s.y - 300.0) < r + 16.0
    assert abs(veh.pos_geodetic()[2] - (veh.home[2] + 150.0)) < 1.0


def test_handover_loiter_starts_like_the_arduplane_harness():
    from rendezvous_sitl import handover

    veh = Vehicle(Config(sysid=1, start=(300.0, -200.0, 150.0), heading_deg=45.0, airspeed=20.0, handover="loiter"))
    w = Wire()
    msgs = collect(veh, w, 3.0)
    hb = [m for m in msgs if m.get_type() == "HEARTBEAT"][-1]
    mc = [m for m in msgs if m.get_type() == "MISSION_CURRENT"][-1]
    assert (hb.custom_mode, hb.base_mode, hb.system_status) == (AUTO, 217, C.MAV_STATE_ACTIVE)
    assert (mc.seq, mc.total, mc.mission_state, mc.mission_mode) == (2, 2, C.MISSION_STATE_ACTIVE, 1)
    assert [it.command for it in veh.server.items] == [16, 22, 17]
    # home on the ground below the centre; the circle ArduPlane flies (wider than commanded:
    # EAS2TAS^2 and its radial error) passes through the start at its course
    cx, cy = veh.circle[:2]
    flown = veh.ac.loiter_flown_radius(veh.circle[3])
    assert 120.0 < flown < 130.0  # 100 m commanded
    centre = handover.centre((300.0, -200.0), 45.0, flown)
    assert math.hypot(cx - centre[0], cy - centre[1]) < 1.5  # (the flown radius moves with the airspeed)
    assert math.hypot(veh.home_enu[0] - cx, veh.home_enu[1] - cy) < 0.01 and veh.home[2] == veh.origin.alt_m
    # (it starts wings level: the roll into the loiter costs ArduPlane a metre or two)
    assert abs(veh.pos_geodetic()[2] - veh.origin.enu_to_geodetic(300.0, -200.0, 150.0)[2]) < 2.5
    collect(veh, w, 60.0)
    s = veh.ac.state
    assert abs(math.hypot(s.x - cx, s.y - cy) - flown) < 3.0 and veh.cur == 2


def _loiter_after_cruise(radius: float, mode=None):
    """Cruise straight (FBWA, 22 m/s, 100 m above the 584 m origin) for 30 s, then LOITER:
    the vehicle, its wire, the entry position and the track (t since entry, x, y, z)."""
    veh = Vehicle(Config(sysid=1, start=(0.0, 0.0, 100.0), heading_deg=20.0, airspeed=22.0, armed=True,
                         mode=mode if mode is not None else 5, ap=ApParams(AIRSPEED_CRUISE=22.0)))
    w = Wire()
    veh.set_param("WP_LOITER_RAD", radius)
    collect(veh, w, 30.0)
    s = veh.ac.state
    entry = (s.x, s.y, s.z)
    assert command(veh, w, SET_MODE, C.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, LOITER) == C.MAV_RESULT_ACCEPTED
    track = []
    for i in range(int(80 / 0.02)):
        veh.step(0.02)
        w.down(veh.drain())
        if i % 5 == 0:
            track.append((i * 0.02, veh.ac.state.x, veh.ac.state.y, veh.ac.state.z))
    return veh, w, entry, track


def test_loiter_circles_where_it_was_entered_as_arduplane_does():
    # ArduPlane 4.5.6 SITL, WP_LOITER_RAD 80, 22 m/s, 684 m AMSL, LOITER from straight flight:
    # out to 133 m from the entry point within 10 s, then 102.4-103.2 m from it, clockwise,
    # at the entry altitude (within 3 m while settling).
    veh, _, (ex, ey, ez), track = _loiter_after_cruise(80.0)
    dist = [(t, math.hypot(x - ex, y - ey), z) for t, x, y, z in track]
    assert 126.0 < max(d for t, d, _ in dist if t < 15.0) < 138.0
    steady = [d for t, d, _ in dist if t > 30.0]
    assert 101.0 < min(steady) and max(steady) < 104.0
    assert all(abs(z - ez) < 3.5 for _, _, z in dist)
    (t0, x0, y0, _), (t1, x1, y1, _) = track[-20], track[-1]
    cross = (x0 - ex) * (y1 - y0) - (y0 - ey) * (x1 - x0)
    assert cross < 0  # clockwise seen from above
    # WP_LOITER_RAD's sign is the direction: negative, counter-clockwise (ArduPlane's update_loiter)
    _, _, (ex, ey, _), track = _loiter_after_cruise(-80.0)
    (t0, x0, y0, _), (t1, x1, y1, _) = track[-20], track[-1]
    assert (x0 - ex) * (y1 - y0) - (y0 - ey) * (x1 - x0) > 0
    assert 101.0 < math.hypot(x1 - ex, y1 - ey) < 104.0


def test_position_target_reports_the_loiter_point_and_nothing_in_manual():
    veh, w = make(armed=True, mode=MANUAL)
    msgs = collect(veh, w, 5.0)
    assert not [m for m in msgs if m.get_type() == "POSITION_TARGET_GLOBAL_INT"]  # ArduPlane: none in MANUAL
    s = veh.ac.state
    entry = veh.origin.enu_to_geodetic(s.x, s.y, s.z)
    assert command(veh, w, SET_MODE, C.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, LOITER) == C.MAV_RESULT_ACCEPTED
    msgs = collect(veh, w, 10.0)
    pt = [m for m in msgs if m.get_type() == "POSITION_TARGET_GLOBAL_INT"]
    assert 9 <= len(pt) <= 11  # 1 Hz by default, as ArduPlane's extended status
    m = pt[-1]
    assert (m.coordinate_frame, m.type_mask) == (C.MAV_FRAME_GLOBAL, 0xFDF8)
    e, n, _ = veh.origin.geodetic_to_enu(m.lat_int / 1e7, m.lon_int / 1e7, 0.0)
    ee, en, _ = veh.origin.geodetic_to_enu(entry[0], entry[1], 0.0)
    assert math.hypot(e - ee, n - en) < 1.0 and abs(m.alt - entry[2]) < 0.5
