"""The "ap" guidance (apmodel.py): ArduPlane's waypoint completion, its messages, loiter
goals, parameters, wind and airspeed conversions, flown in-process through the vehicle.
How closely it matches the real binary: test_apguide.py."""

import math

import pytest

from conftest import Wire, command, item_int, upload

from rendezvous_sitl.apmodel import ApAircraft, ApParams, Wind, autopilot_eas2tas, eas2tas
from rendezvous_sitl.mav import mavlink as C
from rendezvous_sitl.vehicle import AUTO, Config, Vehicle

ARM, SET_MODE = 400, 176


def make(**kw):
    kw = {"sysid": 1, "start": (0.0, 0.0, 100.0), "heading_deg": 0.0, "airspeed": 22.0, "gps_delay_s": 0.0,
          "guidance": "ap", **kw}
    kw.setdefault("ap", ApParams(AIRSPEED_CRUISE=kw["airspeed"]))
    veh = Vehicle(Config(**kw))
    veh._after_step()  # the GPS fix at t = 0
    return veh, Wire()


def wp_items(veh, wps, extra_before=None):
    """wps: (x, y, z, param2, param3) or a ready item (DO commands) in sequence."""
    o = veh.origin
    its = [item_int(0, o.lat, o.lon, 0.0, frame=0)]
    for w in wps:
        if not isinstance(w, tuple):
            w.seq = len(its)
            its.append(w)
            continue
        x, y, z, p2, p3 = w
        lat, lon, h = o.enu_to_geodetic(x, y, z)
        its.append(item_int(len(its), lat, lon, h - o.alt_m, p2=p2, p3=p3))
    return its


def run(veh, w, seconds):
    """Steps; returns [(t, message)] of what it sent, and its events."""
    msgs, events = [], []
    for _ in range(int(round(seconds / 0.02))):
        veh.step(0.02)
        msgs.extend((veh.sim_t, m) for m in w.down(veh.drain()))
        events.extend(veh.events)
        veh.events.clear()
    return msgs, events


def start(veh, w, items):
    assert upload(veh, w, items).type == 0
    assert command(veh, w, ARM, 1) == 0
    assert command(veh, w, SET_MODE, 1, AUTO) == 0


def texts(msgs):
    return [(t, m.text if isinstance(m.text, str) else m.text.decode()) for t, m in msgs if m.get_type() == "STATUSTEXT"]


def test_eas2tas_of_the_sitl_sensor_and_of_the_autopilot():
    # SITL's airspeed sensor: 22 m/s EAS is 23.15 m/s true at 684 m AMSL (measured: 23.21)
    assert eas2tas(684.0) == pytest.approx(1.0521, abs=2e-4)
    assert eas2tas(0.0) == pytest.approx(math.sqrt(1.225 * 287.26 * 298.15 / 101325.0), abs=1e-6)
    # the autopilot's own estimate, from its calibration temperature: loiter 150 m -> 170 m
    assert 150.0 * autopilot_eas2tas(684.0, 584.0) ** 2 == pytest.approx(170.2, abs=0.5)


def test_waypoint_with_radius_reached_or_passed_like_arduplane():
    """param2 > 0: "Reached" within it; flown past the line through the waypoint
    perpendicular to the leg outside it: "Passed" (with the truncated distance)."""
    veh, w = make()
    # waypoint 1 dead ahead (reached within 2 m); waypoint 2 only 80 m after a 70 deg turn: the
    # aircraft, still swinging out of the turn, crosses its finish line well outside 2 m
    its = wp_items(veh, [(0, 600, 100, 2.0, 0.0), (75, 627, 100, 2.0, 0.0), (900, 927, 100, 2.0, 0.0)])
    start(veh, w, its)
    msgs, ev = run(veh, w, 90)
    t = [s for _, s in texts(msgs)]
    assert any(s.startswith("Reached waypoint #1 dist ") for s in t), t
    reached = {e["seq"]: e for e in ev if e["event"] == "item_reached"}
    assert reached[1]["by"] == "radius" and reached[1]["dist_m"] <= 2.0
    for seq in (2, 3):
        r = reached[seq]
        assert (r["by"] == "radius") == (r["dist_m"] <= 2.0)
        want = "Reached" if r["by"] == "radius" else "Passed"
        assert f"{want} waypoint #{seq} dist {int(r['dist_m'])}m" in t, (t, r)
    assert any(s.startswith("Passed waypoint") for s in t), t


def test_waypoint_without_radius_uses_the_turn_distance():
    """param2 = 0: accepted at min(WP_RADIUS x EAS2TAS^2, L1) x min(turn, 90) / 90 before it."""
    for turn_deg in (30.0, 90.0, 150.0):
        veh, w = make()
        th = math.radians(turn_deg)
        its = wp_items(veh, [(0, 800, 100, 0.0, 0.0), (600 * math.sin(th), 800 + 600 * math.cos(th), 100, 0.0, 0.0)])
        start(veh, w, its)
        msgs, ev = run(veh, w, 45)
        (r,) = [e for e in ev if e["event"] == "item_reached" and e["seq"] == 1]
        d90 = min(50.0 * veh.ac.ap_e2t() ** 2, veh.ac.l1.l1_dist)
        expect = d90 * min(turn_deg, 90.0) / 90.0
        assert r["by"] == "radius"
        # checked at the 10 Hz navigation tick: up to one tick (2.3 m) inside the distance
        assert expect - 2.6 <= r["dist_m"] <= expect + 1e-6, (turn_deg, expect, r["dist_m"])


def test_pass_by_distance_flies_beyond_the_waypoint():
    veh, w = make()
    its = wp_items(veh, [(0, 600, 100, 0.0, 60.0), (600, 660, 100, 2.0, 0.0)])
    start(veh, w, its)
    msgs, ev = run(veh, w, 45)
    (r,) = [e for e in ev if e["event"] == "item_reached" and e["seq"] == 1]
    assert r["enu"][1] > 650.0  # completed on the line 60 m beyond it


def test_one_mission_item_reached_per_navigation_tick():
    """ArduPilot has one pending MISSION_ITEM_REACHED per link: a waypoint and the DO item
    after it complete in one tick, and only the DO item's is sent (seen on the binary)."""
    veh, w = make()
    speed = item_int(0, 0, 0, 0.0, command=C.MAV_CMD_DO_CHANGE_SPEED, frame=2, p1=0, p2=25.0, p3=-1)
    its = wp_items(veh, [(0, 600, 100, 2.0, 0.0), speed, (0, 1200, 100, 2.0, 0.0)])
    start(veh, w, its)
    msgs, ev = run(veh, w, 60)
    sent = [m.seq for _, m in msgs if m.get_type() == "MISSION_ITEM_REACHED"]
    assert sent == [2, 3], sent
    assert [e["seq"] for e in ev if e["event"] == "item_reached"] == [1, 2, 3]  # the log has all


def test_loiter_turns_complete_after_the_turns_and_leave_towards_the_next_waypoint():
    veh, w = make()
    o = veh.origin
    lat, lon, h = o.enu_to_geodetic(0, 700, 100)
    loiter = item_int(0, lat, lon, h - o.alt_m, command=C.MAV_CMD_NAV_LOITER_TURNS, p1=2.0, p3=120.0)
    its = wp_items(veh, [(0, 300, 100, 2.0, 0.0), loiter, (1500, 700, 100, 2.0, 0.0)])
    start(veh, w, its)
    msgs, ev = run(veh, w, 200)
    t = texts(msgs)
    (done,) = [tt for tt, s in t if s == "Loiter orbits complete"]
    (enter,) = [e for e in ev if e["event"] == "loiter_enter"]
    r = 120.0 * veh.ac.ap_e2t() ** 2
    circle_time = 2 * math.pi * (r + 5.0) / veh.ac.state.tas
    assert 2 * circle_time * 0.9 < done - enter["sim_time_s"] < 3 * circle_time  # two turns, then the exit heading
    (r3,) = [e for e in ev if e["event"] == "item_reached" and e["seq"] == 3]
    assert r3["sim_time_s"] > done


def test_gusts_are_seeded_and_have_the_asked_statistics():
    a, b, c = Wind(3.0, -1.0, 1.5, 2.0, seed=7), Wind(3.0, -1.0, 1.5, 2.0, seed=7), Wind(3.0, -1.0, 1.5, 2.0, seed=8)
    sa, sb, sc = [], [], []
    for _ in range(100_000):
        for wnd, out in ((a, sa), (b, sb), (c, sc)):
            wnd.step(0.02)
            out.append(wnd.velocity())
    assert sa == sb and sa != sc
    e = [v[0] - 3.0 for v in sa]
    mean = sum(e) / len(e)
    std = math.sqrt(sum((x - mean) ** 2 for x in e) / len(e))
    assert abs(mean) < 0.3 and 1.2 < std < 1.8
    # correlation after one time constant: exp(-1)
    lag = 100
    r = sum(e[i] * e[i + lag] for i in range(len(e) - lag)) / sum(x * x for x in e[:-lag])
    assert 0.25 < r < 0.5


def test_gusty_flight_is_reproducible_with_its_seed():
    def fly(seed):
        veh, w = make(wind_e=3.0, gust_std=2.0, gust_tau=3.0, wind_seed=seed)
        start(veh, w, wp_items(veh, [(0, 1500, 100, 2.0, 0.0)]))
        run(veh, w, 40)
        return veh.ac.state.x, veh.ac.state.y
    assert fly(1) == fly(1) and fly(1) != fly(2)


def test_parameters_by_arduplane_name_read_and_set():
    veh, w = make()
    veh.drain()
    names = ("AIRSPEED_CRUISE", "AIRSPEED_MIN", "AIRSPEED_MAX", "ROLL_LIMIT_DEG", "TECS_CLMB_MAX", "TECS_SINK_MAX",
             "NAVL1_PERIOD", "NAVL1_DAMPING", "WP_RADIUS", "WP_LOITER_RAD")
    want = (22.0, 10.0, 30.0, 65.0, 5.0, 5.0, 15.0, 0.75, 50.0, 80.0)
    for name, value in zip(names, want):
        veh.handle(w.up(C.MAVLink_param_request_read_message(1, 1, name.encode(), -1)), 0)
        (pv,) = w.down(veh.drain())
        assert pv.param_value == pytest.approx(value), name
    veh.handle(w.up(C.MAVLink_param_set_message(1, 1, b"NAVL1_PERIOD", 10.0, C.MAV_PARAM_TYPE_REAL32)), 0)
    (pv,) = w.down(veh.drain())
    assert pv.param_value == 10.0 and veh.ac.p.NAVL1_PERIOD == 10.0  # the model reads it at once


def test_shorter_l1_period_tracks_dense_arcs_tighter():
    """Section 8's observation: the steady offset outside a 150 m circle of 20 m-spaced
    waypoints shrinks with NAVL1_PERIOD (15 s: ~24 m, 10 s: ~12 m)."""
    offsets = {}
    for period in (15.0, 10.0):
        veh, w = make(start=(-300.0, 150.0, 100.0), heading_deg=90.0, ap=ApParams(NAVL1_PERIOD=period))
        R, c = 150.0, 20.0
        n = int(2 * math.pi * R / c)
        ring = [(R * math.sin(2 * math.pi * k / n), R * math.cos(2 * math.pi * k / n), 100.0, 0.0, 0.0)
                for k in range(1, 2 * n + 1)]  # two turns
        start(veh, w, wp_items(veh, [(0.0, 150.0, 100.0, 0.0, 0.0)] + ring))
        radii = []
        for _ in range(int(120 / 0.02)):
            veh.step(0.02)
            veh.drain()
            if n + 1 < veh.cur <= 2 * n and veh.mode == AUTO:  # the second turn
                radii.append(math.hypot(veh.ac.state.x, veh.ac.state.y))
        assert len(radii) > 1000
        offsets[period] = sum(radii) / len(radii) - R
    assert 21.0 < offsets[15.0] < 27.0 and 9.0 < offsets[10.0] < 15.0, offsets


def test_vfr_hud_reports_equivalent_airspeed_and_true_ground_speed():
    veh, w = make()
    msgs, _ = run(veh, w, 2)
    hud = [m for _, m in msgs if m.get_type() == "VFR_HUD"][-1]
    assert hud.airspeed == pytest.approx(22.0, abs=0.05)
    assert hud.groundspeed == pytest.approx(22.0 * veh.ac.e2t() / math.cos(veh.ac.alpha), abs=0.05)


def test_model_alone_holds_trim():
    ac = ApAircraft(0.0, 0.0, 100.0, 0.0, 22.0, origin_alt=584.0, curved=False)
    ac.begin_heading(0.0, 100.0)
    for _ in range(3000):
        ac.step(0.02)
    assert ac.state.h == pytest.approx(100.0, abs=0.1) and ac.eas() == pytest.approx(22.0, abs=0.02)
    assert abs(ac.state.x) < 0.01 and ac.state.y == pytest.approx(60.0 * 22.0 * ac.e2t() / math.cos(ac.alpha), rel=1e-3)


def test_simulate_flies_as_the_vehicle_does():
    """apmodel.simulate (the Rust copy's reference) and the stub vehicle fly one model: the
    same mission completes its waypoints at the same ticks and places (the items' 1e-7 deg
    lat/lon rounding aside)."""
    from rendezvous_sitl.apmodel import simulate

    wps = [(0.0, 800.0, 100.0), (600.0, 1400.0, 140.0), (600.0, 2200.0, 100.0)]
    veh, w = make()
    start(veh, w, wp_items(veh, [(x, y, z, 2.0, 0.0) for x, y, z in wps]))
    msgs, ev = run(veh, w, 160)
    got = [(e["seq"], e["sim_time_s"], e["enu"]) for e in ev if e["event"] == "item_reached"]
    ref = simulate(wps, [2.0], ApParams(AIRSPEED_CRUISE=22.0), start=(0.0, 0.0, 100.0, 0.0, 22.0), origin_alt=584.0)
    assert [g[0] for g in got] == [1, 2, 3]
    for (seq, t, enu), (i, rt, x, y, z, how, d) in zip(got, ref["events"]):
        assert abs(t - rt) < 0.1 + 1e-6 and math.dist(enu, (x, y, z)) < 0.5, (seq, t, rt, enu, (x, y, z))
