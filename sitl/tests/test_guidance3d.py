"""The paper3d guidance (`--guidance paper3d`): 3-D pure pursuit of a carrot on the
waypoint polyline, the velocity vector turning at most at the inclined-plane bound
omega_max(theta) = V / r(theta), r(theta) = V^2 / (g (sqrt(eta^2 + sin^2 theta - 1) - sin theta)).

Paths are what the planner sends: arcs in inclined planes discretised into waypoints ~10 m
apart with a 3 m acceptance radius, flown at constant airspeed; the planner's timing is
polyline length / airspeed.
"""

import math

from conftest import Wire, command, fly, upload
from test_flight import mission_items

from rendezvous_sitl.model import G, inclined_turn_radius, inclined_turn_rate
from rendezvous_sitl.vehicle import AUTO, Config, Vehicle

ARM, SET_MODE = 400, 176
V, ETA = 20.0, 2.5


def polyline_length(pts):
    return sum(math.dist(p, q) for p, q in zip(pts, pts[1:]))


def dist_to_polyline(p, pts):
    best = math.inf
    for a, b in zip(pts, pts[1:]):
        d = [b[i] - a[i] for i in range(3)]
        dd = sum(v * v for v in d)
        u = 0.0 if dd == 0 else max(0.0, min(1.0, sum((p[i] - a[i]) * d[i] for i in range(3)) / dd))
        best = min(best, math.dist(p, [a[i] + u * d[i] for i in range(3)]))
    return best


def fly_path(wps, start, heading_deg, seconds=None, guidance="paper3d", eta=ETA, radius=3.0):
    cfg = Config(sysid=1, start=start, heading_deg=heading_deg, airspeed=V, gps_delay_s=0.0, guidance=guidance)
    cfg.limits.load_factor = eta
    veh, w = Vehicle(cfg), Wire()
    assert upload(veh, w, mission_items(veh, wps, radius=radius)).type == 0
    fly(veh, 0.02)
    assert command(veh, w, ARM, 1) == 0
    assert command(veh, w, SET_MODE, 1, AUTO) == 0
    t0 = veh.sim_t
    if seconds is None:
        seconds = polyline_length([start] + wps) / V + 5.0
    ev, samples = fly(veh, seconds)
    ca = {e["seq"]: e for e in ev if e["event"] == "closest_approach"}
    return veh, t0, ev, samples, ca


def check_bound(samples, eta=ETA):
    """At every step: omega <= omega_max(theta of the turn plane), load factor <= eta."""
    peak = 0.0
    for t, x, y, z, rate, v, bank, omega, theta, load in samples:
        bound = inclined_turn_rate(eta, v, theta)
        assert omega <= bound + 1e-9, (t, omega, bound, theta)
        assert load <= eta + 1e-6, (t, load)
        peak = max(peak, omega / bound)
    return peak


def vertical_loop(chord, fac=1.05, y0=0.0, z0=100.0, x=0.0):
    """A full loop in the vertical north-up plane, from (x, y0, z0) heading north."""
    r = inclined_turn_radius(ETA, V, math.pi / 2) * fac
    n = math.ceil(2 * math.pi * r / chord)
    pts = [(x, y0 + r * math.sin(2 * math.pi * i / n), z0 + r - r * math.cos(2 * math.pi * i / n))
           for i in range(1, n + 1)]
    return r, pts


def helix(chord, gamma, turns, fac=1.1, c=(0.0, 0.0, 100.0)):
    """Climbing helix (climb angle gamma) round a vertical axis; its turn plane is inclined
    gamma and its radius of curvature rho / cos^2 gamma is fac x the bound r(gamma)."""
    rho = fac * inclined_turn_radius(ETA, V, gamma) * math.cos(gamma) ** 2
    step = chord * math.cos(gamma) / rho  # chord's horizontal angle
    n = math.ceil(turns * 2 * math.pi / step)
    b = rho * math.tan(gamma)  # climb per radian
    # starts at (c.x + rho, c.y, c.z) heading north, counter-clockwise seen from above
    return rho, [(c[0] + rho * math.cos(i * step), c[1] + rho * math.sin(i * step), c[2] + b * i * step)
                 for i in range(1, n + 1)]


def s_turn(chord, theta, alpha, fac=1.1, o=(0.0, 0.0, 100.0)):
    """Two arcs (left by alpha, then right by alpha) in a plane inclined theta that contains
    the north axis; starts at o heading north."""
    r = fac * inclined_turn_radius(ETA, V, theta)
    e1 = (0.0, 1.0, 0.0)
    e2 = (-math.cos(theta), 0.0, math.sin(theta))  # "left" in the plane, climbing
    pts, a_pt, b_pt = [], 0.0, 0.0
    n = math.ceil(alpha * r / chord)
    for i in range(1, n + 1):  # left arc, centre at (0, r) in plane coordinates
        t = alpha * i / n
        pts.append((r * math.sin(t), r - r * math.cos(t)))
    a_pt, b_pt = pts[-1]
    # right arc: centre on the other side, tangent continuous
    cx, cy = a_pt + r * math.sin(alpha), b_pt - r * math.cos(alpha)  # centre = point - r * left normal
    for i in range(1, n + 1):
        t = alpha - alpha * i / n
        pts.append((cx - r * math.sin(t), cy + r * math.cos(t)))
    out = [tuple(o[k] + p * e1[k] + q * e2[k] for k in range(3)) for p, q in pts]
    return r, out


def test_inclined_turn_bound_formula():
    # theta = 0: the level turn V^2 / (g sqrt(eta^2 - 1)); theta = 90 deg: V^2 / (g (eta - 1))
    assert abs(inclined_turn_radius(ETA, V, 0.0) - V * V / (G * math.sqrt(ETA ** 2 - 1))) < 1e-9
    assert abs(inclined_turn_radius(ETA, V, math.pi / 2) - V * V / (G * (ETA - 1))) < 1e-9
    assert abs(inclined_turn_rate(ETA, V, 0.7) * inclined_turn_radius(ETA, V, 0.7) - V) < 1e-9
    radii = [inclined_turn_radius(ETA, V, math.radians(d)) for d in range(0, 91, 5)]
    assert radii == sorted(radii)  # steeper planes need wider turns


def test_vertical_loop_followed_closely_and_on_time():
    """A loop in a vertical plane, radius 1.05 x the vertical-plane bound, 9-12 m chords:
    followed within 2 m; loop time within 0.5% of polyline length / airspeed."""
    for chord in (9.0, 10.5, 12.0):
        r, loop = vertical_loop(chord)
        wps = [(0.0, 0.0, 100.0)] + loop + [(0.0, 150.0, 100.0)]
        veh, t0, ev, s, ca = fly_path(wps, (0.0, -150.0, 100.0), 0.0)
        reached = [e for e in ev if e["event"] == "item_reached"]
        assert [e["seq"] for e in reached] == list(range(1, len(wps) + 1))
        assert all(e["dist_m"] <= 3.0 + 1e-9 or e["by"] == "plane" for e in reached)
        i_end = len(loop) + 1  # seq of the loop's last waypoint (the loop's start point again)
        t_a, t_b = ca[1]["at_sim_time_s"], ca[i_end]["at_sim_time_s"]
        looped = [p[1:4] for p in s if t_a <= p[0] <= t_b]
        dev = max(dist_to_polyline(p, [wps[0]] + loop) for p in looped)
        assert dev < 2.0, (chord, dev)
        planned = polyline_length([wps[0]] + loop) / V
        err = (t_b - t_a - planned) / planned
        assert abs(err) < 0.005, (chord, err)
        # and the whole flight, straights included
        total = ca[len(wps)]["at_sim_time_s"] - t0
        assert abs(total - polyline_length([(0.0, -150.0, 100.0)] + wps) / V) < 0.1
        assert check_bound(s) > 0.9  # it needs (almost) all the vertical-plane bound


def test_climbing_helix():
    for gamma in (math.radians(15), math.radians(35)):
        rho, hel = helix(10.0, gamma, 2.0)
        start = (rho, -150.0, 100.0)
        wps = [(rho, 0.0, 100.0)] + [(p[0], p[1], p[2]) for p in hel]
        veh, t0, ev, s, ca = fly_path(wps, start, 0.0)
        n = len(wps)
        assert [e["seq"] for e in ev if e["event"] == "item_reached"] == list(range(1, n + 1))
        t_a, t_b = ca[1]["at_sim_time_s"], ca[n]["at_sim_time_s"]
        dev = max(dist_to_polyline(p[1:4], wps) for p in s if t_a <= p[0] <= t_b)
        assert dev < 2.0, dev
        planned = polyline_length(wps) / V
        assert abs((t_b - t_a - planned) / planned) < 0.005
        climb = [(b[3] - a[3]) / (b[0] - a[0]) for a, b in zip(s, s[1:]) if t_a + 5 < a[0] < t_b - 1]
        assert min(climb) > V * math.sin(gamma) * 0.9  # climbs at the path's angle (no climb limit)
        check_bound(s)


def test_inclined_plane_s_turn():
    for theta in (math.radians(45), math.radians(80)):
        r, st = s_turn(10.0, theta, math.radians(120))
        wps = [(0.0, 0.0, 100.0)] + st
        veh, t0, ev, s, ca = fly_path(wps, (0.0, -150.0, 100.0), 0.0)
        n = len(wps)
        assert [e["seq"] for e in ev if e["event"] == "item_reached"] == list(range(1, n + 1))
        t_a, t_b = ca[1]["at_sim_time_s"], ca[n]["at_sim_time_s"]
        on_path = [p for p in s if t_a <= p[0] <= t_b]
        dev = max(dist_to_polyline(p[1:4], wps) for p in on_path)
        assert dev < 2.0, dev
        planned = polyline_length(wps) / V
        assert abs((t_b - t_a - planned) / planned) < 0.005
        # it turns in the inclined plane, not horizontally
        turning = [p for p in on_path if p[7] > 0.5 * inclined_turn_rate(ETA, V, theta)]
        assert turning and all(abs(p[8] - theta) < math.radians(10) for p in turning[20:-20])
        check_bound(s)


def test_turn_rate_never_exceeds_inclined_plane_bound():
    """Hairpins straight up, behind and down, and a loiter afterwards: the bound holds at
    every step (and is reached)."""
    for eta in (1.5, 2.5, 4.0):
        wps = [(0.0, 100.0, 300.0), (0.0, 50.0, 100.0), (80.0, 0.0, 100.0), (0.0, 0.0, 400.0),
               (-100.0, 200.0, 50.0)]
        veh, t0, ev, s, ca = fly_path(wps, (0.0, 0.0, 100.0), 0.0, seconds=120.0, eta=eta)
        assert [e["seq"] for e in ev if e["event"] == "item_reached"] == [1, 2, 3, 4, 5]
        peak = check_bound([p for p in s], eta)
        assert peak > 0.999
        assert max(p[7] for p in s) <= inclined_turn_rate(eta, V, 0.0) + 1e-9


def test_dense_3d_path_timing_within_0_3_percent():
    """A long composite path (straights, vertical loop, helix, inclined S-turn, climbs and
    dives) at 3 m and at 10 m chords: total flight time vs polyline length / airspeed."""
    errors = {}
    for chord in (3.0, 10.0):
        pts = [(0.0, 0.0, 100.0)]
        _, loop = vertical_loop(chord, fac=1.1)
        pts += loop
        pts.append((0.0, 200.0, 100.0))
        rho, hel = helix(chord, math.radians(25), 1.25)  # from (rho, 0, 100) heading north
        pts += [(p[0] - rho, p[1] + 200.0, p[2]) for p in hel]  # ... moved to start at (0, 200, 100)
        end = pts[-1]
        _, st = s_turn(chord, math.radians(60), math.radians(90), o=end)
        # a straight leg (climbing) to the S-turn
        far = (end[0] - 300.0, end[1] + 300.0, end[2] + 50.0)
        pts.append(far)
        pts += [(far[0] + p[0] - end[0], far[1] + p[1] - end[1], far[2] + p[2] - end[2]) for p in st]
        last = pts[-1]
        pts.append((last[0], last[1] + 300.0, last[2] - 120.0))  # a 22 deg dive
        start = (0.0, -100.0, 100.0)
        veh, t0, ev, s, ca = fly_path(pts, start, 0.0)
        n = len(pts)
        assert [e["seq"] for e in ev if e["event"] == "item_reached"] == list(range(1, n + 1))
        planned = polyline_length([start] + pts) / V
        flown = ca[n]["at_sim_time_s"] - t0
        errors[chord] = (flown - planned) / planned
        assert ca[n]["dist_m"] < 1.0
        check_bound(s)
    assert all(abs(e) < 0.003 for e in errors.values()), errors


def test_arduplane_guidance_cannot_fly_a_vertical_loop_on_time():
    """Why the paper3d mode exists: ArduPlane (and "ap") turns the loop's back-and-forth
    horizontal projection into flat turns and climb-limited altitude changes."""
    r, loop = vertical_loop(10.0)
    wps = [(0.0, 0.0, 100.0)] + loop + [(0.0, 150.0, 100.0)]
    planned = polyline_length([(0.0, -150.0, 100.0)] + wps) / V
    veh, t0, ev, s, ca = fly_path(wps, (0.0, -150.0, 100.0), 0.0, guidance="ap", seconds=planned + 60)
    flown = ca[len(wps)]["at_sim_time_s"] - t0 if len(wps) in ca else math.inf
    assert flown - planned > 3.0
