"""Commands, modes, start-up behaviour and telemetry of the vehicle."""

import math

from conftest import Wire, command, item_int, upload

from rendezvous_sitl.mav import mavlink as C
from rendezvous_sitl.vehicle import AUTO, GUIDED, MANUAL, RTL, Config, Vehicle

ARM, SET_MODE, START, SET_CURRENT, SPEED, REQ_MSG, INTERVAL = 400, 176, 300, 224, 178, 512, 511


def make(**kw):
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
    assert command(veh, w, REQ_MSG, 242) == C.MAV_RESULT_FAILED
    assert command(veh, w, ARM, 1) == C.MAV_RESULT_FAILED
    msgs = collect(veh, w, 1.0)
    assert [m for m in msgs if m.get_type() == "HOME_POSITION"]  # sent once the fix arrives
    gps = [m for m in msgs if m.get_type() == "GPS_RAW_INT"]
    assert gps[-1].fix_type == 3 and gps[-1].lat != 0
    gpi = [m for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"][-1]
    lat, lon, alt = veh.pos_geodetic()
    assert gpi.lat == round(lat * 1e7) and gpi.lon == round(lon * 1e7) and gpi.alt == round(alt * 1000)
    assert gpi.relative_alt == round((alt - veh.home[2]) * 1000)
    assert gpi.time_boot_ms == veh.sim_ms  # simulated time since boot
    veh.handle(w.up(C.MAVLink_command_long_message(1, 1, REQ_MSG, 0, 242, 0, 0, 0, 0, 0, 0)), 0)
    out = w.down(veh.drain())
    assert [m.get_type() for m in out] == ["COMMAND_ACK", "HOME_POSITION"]
    assert out[0].result == 0 and out[1].latitude == round(veh.home[0] * 1e7)
    assert command(veh, w, ARM, 1) == C.MAV_RESULT_ACCEPTED and veh.armed


def test_heartbeat_and_rates():
    veh, w = make()
    msgs = collect(veh, w, 2.9)
    hb = [m for m in msgs if m.get_type() == "HEARTBEAT"]
    assert len(hb) == 3  # 1 Hz in simulated time: t = 0, 1, 2
    assert hb[0].type == C.MAV_TYPE_FIXED_WING and hb[0].autopilot == C.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb[0].custom_mode == MANUAL and hb[0].base_mode & C.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb[0].base_mode & C.MAV_MODE_FLAG_SAFETY_ARMED
    assert len([m for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"]) == 30  # 10 Hz: t = 0 .. 2.9
    for t in ("ATTITUDE", "VFR_HUD", "SYS_STATUS", "MISSION_CURRENT", "GPS_RAW_INT"):
        assert [m for m in msgs if m.get_type() == t], t
    # SET_MESSAGE_INTERVAL: 50 ms, then disable
    assert command(veh, w, INTERVAL, 33, 50_000) == 0
    msgs = collect(veh, w, 1.0)
    assert 19 <= len([m for m in msgs if m.get_type() == "GLOBAL_POSITION_INT"]) <= 21
    assert command(veh, w, INTERVAL, 33, -1) == 0
    assert not [m for m in collect(veh, w, 1.0) if m.get_type() == "GLOBAL_POSITION_INT"]
    assert command(veh, w, INTERVAL, 33, 0) == 0  # back to the default
    assert [m for m in collect(veh, w, 1.0) if m.get_type() == "GLOBAL_POSITION_INT"]
    command(veh, w, ARM, 1)
    command(veh, w, SET_MODE, 1, AUTO)  # no mission: complete at once, RTL like ArduPlane
    hb = [m for m in collect(veh, w, 1.0) if m.get_type() == "HEARTBEAT"][-1]
    assert hb.custom_mode == RTL and hb.base_mode & C.MAV_MODE_FLAG_SAFETY_ARMED
    upload(veh, w, simple_mission(veh, 2))
    command(veh, w, SET_MODE, 1, AUTO)
    hb = [m for m in collect(veh, w, 1.0) if m.get_type() == "HEARTBEAT"][-1]
    assert hb.custom_mode == AUTO and hb.base_mode & C.MAV_MODE_FLAG_AUTO_ENABLED
    assert command(veh, w, SET_MODE, 1, 99) == C.MAV_RESULT_FAILED


def test_set_current_and_mission_current():
    veh, w = make()
    upload(veh, w, simple_mission(veh, 3))
    collect(veh, w, 1.2)
    assert command(veh, w, SET_CURRENT, 9) == C.MAV_RESULT_FAILED
    veh.handle(w.up(C.MAVLink_command_long_message(1, 1, SET_CURRENT, 0, 2, 0, 0, 0, 0, 0, 0)), 0)
    out = w.down(veh.drain())
    cur = [m for m in out if m.get_type() == "MISSION_CURRENT"]
    assert cur and cur[-1].seq == 2 and cur[-1].total == 3
    assert cur[-1].mission_id == veh.server.opaque_id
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
    assert command(veh, w, START, 1, 3) == C.MAV_RESULT_DENIED  # non-zero first/last
    # a new mission uploaded while in AUTO: keeps flying the old index
    upload(veh, w, simple_mission(veh, 3, spacing=300.0))
    assert veh.cur == 2 and veh.item_enu(2)[1] == pytest_approx(600.0)


def pytest_approx(v):
    import pytest
    return pytest.approx(v, abs=0.01)


def test_change_speed_command_and_modes():
    veh, w = make()
    collect(veh, w, 1.2)
    assert command(veh, w, SPEED, 0, 24.0, -1) == 0
    collect(veh, w, 20)
    assert abs(veh.ac.eas() - 24.0) < 0.3  # reached at TECS's rate (the sensor's EAS)
    command(veh, w, ARM, 1)
    assert command(veh, w, SET_MODE, 1, GUIDED) == 0
    collect(veh, w, 60)
    cx, cy = veh.circle[0], veh.circle[1]
    # ArduPlane loiters at the radius x EAS2TAS^2 plus a radial error of several metres
    r = veh.circle[3] * veh.ac.ap_e2t() ** 2
    assert r - 1.0 < math.hypot(veh.ac.state.x - cx, veh.ac.state.y - cy) < r + 16.0
    assert command(veh, w, SET_MODE, 1, RTL) == 0
    collect(veh, w, 120)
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
    (nv,) = [m for m in msgs if m.get_type() == "NAMED_VALUE_FLOAT"]
    (ev,) = [e for e in events if e["event"] == "item_reached"]
    assert r.seq == 1 and nv.name in (b"REACH_T", "REACH_T")
    assert abs(nv.value - ev["sim_time_s"]) < 1e-3 and nv.time_boot_ms == ev["time_boot_ms"]
    texts = [m.text if isinstance(m.text, str) else m.text.decode() for m in msgs if m.get_type() == "STATUSTEXT"]
    assert any(t.startswith("Reached waypoint #1 dist ") for t in texts), texts


def test_params():
    veh, w = make()
    veh.handle(w.up(C.MAVLink_param_request_read_message(1, 1, b"ROLL_LIMIT_DEG", -1)), 0)
    (pv,) = w.down(veh.drain())
    assert pv.param_value == 65.0  # ArduPilot SITL's plane.parm (the "ap" model's bank limit)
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
    assert out[1].capabilities & C.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert out[1].capabilities & C.MAV_PROTOCOL_CAPABILITY_MAVLINK2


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
