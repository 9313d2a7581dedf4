"""The fixed-wing model and its guidance, flown in-process through the vehicle.

These are the 2d guidance's tests (`make` defaults to guidance="2d"); those that hold for
any guidance also run with the 3d one (see also test_guidance3d.py)."""

import math

import pytest

from conftest import Wire, command, fly, item_int, upload

from rendezvous_sitl.model import G, Aircraft, State, bank_limit, inclined_turn_rate, max_turn_rate
from rendezvous_sitl.vehicle import AUTO, RTL, Config, Vehicle

ARM, SET_MODE = 400, 176


def make(**kw):
    cfg = Config(**{"sysid": 1, "start": (0.0, 0.0, 100.0), "heading_deg": 0.0, "airspeed": 20.0,
                    "gps_delay_s": 0.1, "guidance": "2d", **kw})
    return Vehicle(cfg), Wire()


def mission_items(veh, wps, radius=5.0, extra=()):
    o = veh.origin
    its = [item_int(0, o.lat, o.lon, 0.0, frame=0)]
    for e, n, u in wps:
        lat, lon, h = o.enu_to_geodetic(e, n, u)
        its.append(item_int(len(its), lat, lon, h - o.alt_m, p2=radius))
    for cmd, frame, p1, p2, p3, enu in extra:
        lat, lon, h = o.enu_to_geodetic(*enu) if enu else (0.0, 0.0, o.alt_m)
        its.append(item_int(len(its), lat if enu else 0, lon if enu else 0, h - o.alt_m if enu else 0.0,
                            command=cmd, frame=frame, p1=p1, p2=p2, p3=p3))
    return its


def start_auto(veh, w):
    fly(veh, 0.2)
    assert command(veh, w, ARM, 1) == 0
    assert command(veh, w, SET_MODE, 1, AUTO) == 0


def check_turn_bound(samples, load_factor, guidance="2d"):
    for _, _, _, _, rate, v, bank, omega, theta, load in samples:
        if guidance == "2d":
            assert abs(bank) <= bank_limit(load_factor) + 1e-12
        else:  # 3d: the velocity vector turns at most at the bound of its turn plane
            assert omega <= inclined_turn_rate(load_factor, v, theta) + 1e-9
            assert load <= load_factor + 1e-6
        assert abs(rate) <= G * math.tan(bank_limit(load_factor)) / v + 1e-9


@pytest.mark.parametrize("guidance", ["2d", "3d"])
def test_reaches_waypoints_in_order_within_radius(guidance):
    veh, w = make(guidance=guidance)
    wps = [(0, 500, 100), (500, 500, 140), (500, -100, 100), (-200, -300, 90)]
    assert upload(veh, w, mission_items(veh, wps, radius=5.0)).type == 0
    start_auto(veh, w)
    ev, samples = fly(veh, 200)
    reached = [e for e in ev if e["event"] == "item_reached"]
    assert [e["seq"] for e in reached] == [1, 2, 3, 4]
    for e, wp in zip(reached, wps):
        assert e["dist_m"] <= 5.0 + 1e-9
        assert math.dist(e["enu"], wp) < 6.0  # also in altitude
        assert e["closest_m"] <= e["dist_m"] + 1.0
    # a waypoint reached takes at least the straight-line flight time
    assert reached[0]["sim_time_s"] > 500 / 20.0 - 3.0
    # end of mission -> RTL (ArduPlane)
    assert any(e["event"] == "mission_complete" for e in ev) and veh.mode == RTL
    check_turn_bound(samples, veh.ac.limits.load_factor, guidance)


def test_turn_rate_never_above_load_factor_bound():
    for eta in (1.2, 1.414, 2.5):
        veh, w = make(heading_deg=90.0)
        veh.ac.limits.load_factor = eta
        # a hairpin behind the aircraft, then a tight loiter asking for less than the minimum radius
        wps = [(-50, 0, 100), (100, 60, 100)]
        upload(veh, w, mission_items(veh, wps, extra=[(17, 6, 0, 0, 10.0, (0, 0, 100))]))
        start_auto(veh, w)
        ev, samples = fly(veh, 120)
        check_turn_bound(samples, eta)
        # it does turn as hard as allowed somewhere
        peak = max(abs(s[4]) / max_turn_rate(eta, s[5]) for s in samples)
        assert peak > 0.99
        # the loiter circle is widened to what the bank limit allows
        r_min = 20.0 ** 2 / (G * math.tan(bank_limit(eta)))
        tail = samples[-1000:]
        radii = [math.hypot(x, y) for _, x, y, *_ in tail]
        assert min(radii) > r_min * 0.95


@pytest.mark.parametrize("guidance", ["2d", "3d"])
def test_follows_arc_of_dense_waypoints_closely(guidance):
    veh, w = make(guidance=guidance, start=(-300.0, 150.0, 100.0), heading_deg=90.0)
    R, spacing = 150.0, 20.0
    n = int(math.pi * R / spacing)  # half circle, clockwise from north point
    arc = [(R * math.sin(i * spacing / R), R * math.cos(i * spacing / R), 100.0) for i in range(n + 1)]
    wps = [(-100.0, 150.0, 100.0)] + arc
    upload(veh, w, mission_items(veh, wps, radius=2.0))
    start_auto(veh, w)
    ev, samples = fly(veh, 60)
    reached = [e for e in ev if e["event"] == "item_reached"]
    assert [e["seq"] for e in reached] == list(range(1, len(wps) + 1))
    t_end = reached[-1]["sim_time_s"]
    # once established on the arc, it stays within a few metres of it up to its end
    on_arc = [(x, y) for t, x, y, *_ in samples if t <= t_end and x > 0 and math.atan2(x, y) > 0.4]
    assert len(on_arc) > 100
    err = max(abs(math.hypot(x, y) - R) for x, y in on_arc)
    assert err < 1.0, err
    check_turn_bound(samples, veh.ac.limits.load_factor, guidance)


def test_climb_sink_and_airspeed_limits():
    veh, w = make()
    veh.ac.limits.max_climb, veh.ac.limits.max_sink, veh.ac.limits.max_accel = 3.0, 2.0, 1.0
    o = veh.origin
    wps = [(0, 800, 250), (0, 1600, 50)]
    its = mission_items(veh, wps)
    its.insert(1, item_int(1, 0, 0, 0.0, command=178, frame=2, p1=0, p2=26.0))
    for i, it in enumerate(its):
        it.seq = i
    upload(veh, w, its)
    start_auto(veh, w)
    ev, s = fly(veh, 120)
    vz = [(b[3] - a[3]) / (b[0] - a[0]) for a, b in zip(s, s[1:])]
    assert max(vz) <= 3.0 + 1e-6 and min(vz) >= -2.0 - 1e-6
    assert max(vz) > 2.9 and min(vz) < -1.9
    dv = [(b[5] - a[5]) / (b[0] - a[0]) for a, b in zip(s, s[1:])]
    assert max(abs(x) for x in dv) <= 1.0 + 1e-6
    # the DO_CHANGE_SPEED target holds while the mission runs; the RTL at its end resets it
    # to cruise (ArduPlane's Mode::enter clears DO_CHANGE_SPEED's target)
    assert max(x[5] for x in s) == pytest.approx(26.0, abs=1e-6)
    assert any(e["event"] == "mode" and e["mode"] == "RTL" for e in ev) and abs(s[-1][5] - 20.0) < 1e-6
    assert [e["seq"] for e in ev if e["event"] == "item_reached"][:1] == [1]  # DO item reported


def test_before_auto_flies_straight_on_its_heading():
    veh, w = make(heading_deg=60.0, start=(100.0, -50.0, 120.0))
    ev, s = fly(veh, 30)
    t, x, y, z = s[-1][:4]
    assert abs(math.degrees(math.atan2(x - 100.0, y + 50.0)) - 60.0) < 1e-6
    assert abs(math.hypot(x - 100.0, y + 50.0) - 20.0 * t) < 1e-3
    # level flight keeps its height above the ellipsoid (not the tangent plane's z)
    assert abs(veh.pos_geodetic()[2] - veh.origin.enu_to_geodetic(100.0, -50.0, 120.0)[2]) < 0.01
    # armed but not in AUTO: still straight
    command(veh, w, ARM, 1)
    fly(veh, 5)
    assert abs(math.degrees(veh.ac.state.heading) - 60.0) < 1e-6


@pytest.mark.parametrize("guidance", ["2d", "3d"])
def test_wind_is_compensated_by_the_ground_track(guidance):
    veh, w = make(guidance=guidance, wind_n=0.0, wind_e=6.0)
    wps = [(0, 600, 100), (-600, 600, 100)]
    upload(veh, w, mission_items(veh, wps, radius=5.0))
    start_auto(veh, w)
    ev, s = fly(veh, 120)
    assert [e["seq"] for e in ev if e["event"] == "item_reached"] == [1, 2]
    # along the first leg (after settling) the track stays near x = 0 despite the cross wind
    leg = [x for t, x, y, *_ in s if 200 < y < 550 and t < 40]
    assert leg and max(abs(x) for x in leg) < 3.0


def test_loiter_unlim_circles_the_point_and_is_never_reached():
    veh, w = make()
    upload(veh, w, mission_items(veh, [(0, 300, 100)], extra=[(17, 6, 0, 0, -80.0, (0, 600, 100))]))
    start_auto(veh, w)
    ev, s = fly(veh, 150)
    assert [e["seq"] for e in ev if e["event"] == "item_reached"] == [1]
    tail = s[-2000:]
    radii = [math.hypot(x, y - 600) for _, x, y, *_ in tail]
    assert max(abs(r - 80.0) for r in radii) < 2.0
    assert all(r[4] < 0 for r in tail)  # negative radius: counter-clockwise


def test_model_step_integrates_a_level_turn():
    ac = Aircraft(State(0.0, 0.0, 100.0, 0.0, 20.0))
    ac.turn_cmd = 0.2
    for _ in range(5000):
        ac.step(0.02)
    assert abs(ac.state.turn_rate - 0.2) < 1e-9
    # a steady circle of radius V / omega = 100 m
    pts = []
    for _ in range(round(2 * math.pi / 0.2 / 0.02)):  # one full circle
        ac.step(0.02)
        pts.append((ac.state.x, ac.state.y))
    cx = sum(p[0] for p in pts) / len(pts)
    cy = sum(p[1] for p in pts) / len(pts)
    assert max(abs(math.hypot(x - cx, y - cy) - 100.0) for x, y in pts) < 0.05


@pytest.mark.parametrize("guidance", ["2d", "3d"])
def test_arrival_time_matches_planned_path_length(guidance):
    """Straight, a dense 90-degree arc, straight: the closest approach to the last waypoint
    comes within a fraction of a second of planned length / airspeed."""
    for R, spacing in ((100.0, 10.0), (60.0, 10.0)):
        veh, w = make(guidance=guidance, start=(0.0, -500.0, 100.0), heading_deg=0.0, gps_delay_s=0.0)
        n = int(round(math.pi / 2 * R / spacing))
        arc = [(R - R * math.cos(i * math.pi / 2 / n), R * math.sin(i * math.pi / 2 / n), 100.0) for i in range(1, n + 1)]
        wps = [(0.0, 0.0, 100.0)] + arc + [(R + 300.0, R, 100.0)]
        upload(veh, w, mission_items(veh, wps, radius=2.0))
        fly(veh, 0.02)
        command(veh, w, ARM, 1)
        command(veh, w, SET_MODE, 1, AUTO)
        t0, y0 = veh.sim_t, veh.ac.state.y
        ev, _ = fly(veh, 70)
        (ca,) = [e for e in ev if e["event"] == "closest_approach" and e["seq"] == len(wps)]
        planned = (-y0 + math.pi / 2 * R + 300.0) / 20.0
        assert ca["dist_m"] < 0.5
        assert abs(ca["at_sim_time_s"] - t0 - planned) < 0.2, (ca, planned)


@pytest.mark.parametrize("guidance", ["2d", "3d"])
def test_equal_length_paths_arrive_together(guidance):
    """Three aircraft on equal-length paths (straight; quarter arcs turning left and right,
    as dense waypoints, then straight), switched to AUTO at one simulated moment: their
    closest approaches to the common target come within a fraction of a second."""
    target = (0.0, 0.0, 120.0)
    L, R, n = 1200.0, 200.0, 32
    straight = L - math.pi / 2 * R
    plans = [((0.0, -L, 120.0), 0.0, [target])]  # straight from the south
    for side in (1.0, -1.0):
        # start at (side*(straight+R), R) heading south, quarter turn towards the target onto
        # the x axis at (side*straight, 0), then straight along it to the target
        ts = [i * math.pi / 2 / n for i in range(1, n + 1)]
        arc = [(side * (straight + R * math.cos(t)), R - R * math.sin(t), 120.0) for t in ts]
        plans.append(((side * (straight + R), R, 120.0), 180.0, arc + [target]))
    for start, _, wps in plans:  # the planned lengths really are equal (chords: ~0.1 m short)
        pts = [start] + wps
        assert abs(sum(math.dist(p[:2], q[:2]) for p, q in zip(pts, pts[1:])) - L) < 1.0
    vehicles = []
    for k, (start, hdg, wps) in enumerate(plans):
        veh, _ = make(guidance=guidance, start=start, heading_deg=hdg, gps_delay_s=0.0, sysid=k + 1)
        w = Wire(sysid=k + 1)
        its = mission_items(veh, wps, radius=2.0)
        for it in its:
            it.target_system = k + 1
        assert upload(veh, w, its).type == 0
        fly(veh, 0.02)
        assert command(veh, w, ARM, 1) == 0
        assert command(veh, w, SET_MODE, 1, AUTO) == 0
        vehicles.append((veh, len(wps)))
    t_start = vehicles[0][0].sim_t
    arrivals = []
    for veh, n_wp in vehicles:
        ev, _ = fly(veh, 65)
        (ca,) = [e for e in ev if e["event"] == "closest_approach" and e["seq"] == n_wp]
        assert ca["dist_m"] < 1.0
        arrivals.append(ca["at_sim_time_s"] - t_start)
    assert abs(arrivals[0] - L / 20.0) < 0.1
    assert max(arrivals) - min(arrivals) < 0.2, arrivals


@pytest.mark.parametrize("guidance", ["2d", "3d"])
def test_flies_a_plan_of_the_rust_planner_and_arrives_together(guidance):
    """Mission items the project's planner made for tests/data/two_uavs.toml (29-m chords,
    ~30-degree turns, climbs and descents), flown from the file's start states."""
    import json
    import os

    from rendezvous_sitl import scenario
    from rendezvous_sitl.mav import mavlink as C

    here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data")
    plan = json.load(open(os.path.join(here, "two_uavs.plan.json")))
    mf = scenario.load(os.path.join(here, "two_uavs.toml"))
    arrivals = []
    for u in plan["uavs"]:
        s = mf.uav(u["id"])
        veh, _ = make(guidance=guidance, sysid=s.sysid, origin=mf.origin, start=s.position, heading_deg=s.heading_deg,
                      airspeed=s.airspeed_mps, gps_delay_s=0.0)
        veh.ac.limits.load_factor = s.max_load_factor
        w = Wire(sysid=s.sysid)
        items = [C.MAVLink_mission_item_int_message(
            s.sysid, 1, it["seq"], it["frame"], it["command"], it["current"], it["autocontinue"], it["param1"],
            it["param2"], it["param3"], it["param4"], it["x"], it["y"], it["z"], 0) for it in u["mission_items"]]
        assert upload(veh, w, items).type == 0
        fly(veh, 0.02)
        command(veh, w, ARM, 1)
        command(veh, w, SET_MODE, 1, AUTO)
        t0 = veh.sim_t
        ev, samples = fly(veh, 70)
        check_turn_bound(samples, s.max_load_factor, guidance)
        target = max(i for i, it in enumerate(u["mission_items"]) if it["command"] == 16)
        assert [e["seq"] for e in ev if e["event"] == "item_reached"] == list(range(1, target + 1))
        (ca,) = [e for e in ev if e["event"] == "closest_approach" and e["seq"] == target]
        assert ca["dist_m"] < 1.0
        arrivals.append(ca["at_sim_time_s"] - t0)
        assert any(e["event"] == "loiter_enter" for e in ev)  # NAV_LOITER_UNLIM after the target
    assert all(abs(a - plan["arrival_time_s"]) < 0.5 for a in arrivals), arrivals
    assert max(arrivals) - min(arrivals) < 0.3, arrivals


def test_idle_circle_and_freeze_before_auto():
    veh, w = make(heading_deg=90.0, idle="circle", loiter_radius=80.0)
    ev, s = fly(veh, 60)
    # circles clockwise through the start state: centre 80 m south of the start
    radii = [math.hypot(x, y + 80.0) for _, x, y, *_ in s]
    assert max(abs(r - 80.0) for r in radii) < 1.5
    assert all(r[4] > 0 for r in s[100:])
    veh, w = make(heading_deg=90.0, idle="freeze", start=(10.0, 20.0, 100.0), gps_delay_s=0.0)
    ev, s = fly(veh, 30)
    assert all((x, y, z) == (10.0, 20.0, 100.0) for _, x, y, z, *_ in s) and veh.sim_t > 29.9
    upload(veh, w, mission_items(veh, [(510.0, 20.0, 100.0)], radius=2.0))
    command(veh, w, ARM, 1)
    command(veh, w, SET_MODE, 1, AUTO)
    t0 = veh.sim_t
    ev, s = fly(veh, 30)
    (ca,) = [e for e in ev if e["event"] == "closest_approach"]
    assert abs(ca["at_sim_time_s"] - t0 - 25.0) < 0.05  # 500 m at 20 m/s from the frozen start
