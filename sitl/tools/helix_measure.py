#!/usr/bin/env python3
"""Measure on ArduPlane SITL how a climbing helix is best flown: as waypoints on its circle
(what the planner uploads), as NAV_LOITER_TURNS, or as NAV_LOITER_TO_ALT.

    helix_measure.py [--rise 100] [--turns 2] [--radius 150] [--airspeed 22] [--instance 10]

Each variant is flown by one ArduPlane instance (ARDUPLANE_BIN or the per-user binary, as
`ap_sitl.py` finds it), still air, after the lead-in of `compare_flight.py`: a left-hand
helix tangent to the lead-in at (L1 + 200 m, 0), of `turns` turns and `rise` metres, then
600 m straight on east at the top. The planned profile climbs evenly with the angle turned
(the gradient the planner sized the helix for). Printed per variant: the time from the
helix's entry to the exit waypoint, the mean radius flown, the largest height error from
the planned profile while turning (entry to the helix's last item), the steepest climb, and
the height error at the exit.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)

import compare_flight as cf  # noqa: E402
from rendezvous_sitl import geo  # noqa: E402

NAV_WAYPOINT, NAV_LOITER_TURNS, NAV_LOITER_TO_ALT, DO_CHANGE_SPEED = 16, 18, 31, 178
FRAME_REL = 6
CHORD_M = 20.0
EXIT_M = 600.0


def variant_items(origin, kind, rise, turns, radius, airspeed):
    """Mission items [cmd, frame, lat, lon, alt, p1, p2, p3, p4] of one variant."""
    def at(x, y):
        lat, lon, _ = origin.enu_to_geodetic(x, y, 0.0)
        return lat, lon

    alt, x0 = cf.ALT, cf.L1_X + 200.0
    items = [[NAV_WAYPOINT, 0, origin.lat, origin.lon, 0.0, 0, 0, 0, 0], [22, FRAME_REL, 0.0, 0.0, alt, 15.0, 0, 0, 0],
             [NAV_WAYPOINT, FRAME_REL, *at(cf.L1_X, 0.0), alt, 0, 0, 0, 0],
             [DO_CHANGE_SPEED, 2, 0.0, 0.0, 0.0, 0.0, airspeed, -1.0, 0],
             [NAV_WAYPOINT, FRAME_REL, *at(x0, 0.0), alt, 0, 2.0, 0, 0]]
    centre = (x0, radius)
    if kind == "waypoints":
        n = max(int(round(2 * math.pi * radius * turns / CHORD_M)), 3)
        for k in range(1, n + 1):
            a = 2 * math.pi * turns * k / n
            x, y = x0 + radius * math.sin(a), radius - radius * math.cos(a)
            items.append([NAV_WAYPOINT, FRAME_REL, *at(x, y), alt + rise * k / n, 0, 2.0, 0, 0])
    elif kind == "loiter_turns":
        # Counter-clockwise: negative radius; param4 1: leave on the tangent towards the next
        # waypoint ("xtrack" exit).
        items.append([NAV_LOITER_TURNS, FRAME_REL, *at(*centre), alt + rise, turns, 0, -radius, 1])
    elif kind == "loiter_to_alt":
        items.append([NAV_LOITER_TO_ALT, FRAME_REL, *at(*centre), alt + rise, 0, -radius, 0, 1])
    else:
        raise ValueError(kind)
    items.append([NAV_WAYPOINT, FRAME_REL, *at(x0 + EXIT_M, 0.0), alt + rise, 0, 2.0, 0, 0])
    items.append([17, FRAME_REL, *at(x0 + EXIT_M + 1000.0, 0.0), alt + rise, 0, 0, 0, 0])
    return items, centre


def fly(kind, a, instance):
    from ap_sitl import ArduPlane

    with ArduPlane(instance, sysid=1, speedup=10.0, params={"AIRSPEED_CRUISE": a.airspeed}) as ap:
        ap.wait_ready()
        home = ap.rec.home
        origin = geo.ArduPilotOrigin(*home)
        items, centre = variant_items(origin, kind, a.rise, a.turns, a.radius, a.airspeed)
        ap.upload([ap.item(i, cmd, lat, lon, alt, p1=p1, p2=p2, p3=p3, p4=p4, frame=fr)
                   for i, (cmd, fr, lat, lon, alt, p1, p2, p3, p4) in enumerate(items)])
        ap.start_auto()
        exit_seq = len(items) - 2
        limit = time.monotonic() + 240.0
        while time.monotonic() < limit:
            ap.pump(1.0)
            if any(s == exit_seq for s, _ in ap.rec.reached):
                break
        else:
            raise TimeoutError(f"{kind}: ArduPlane did not reach the exit waypoint")
        raw = dict(home=home, items=items, samples=[[s.t, s.lat, s.lon, s.alt, s.vn, s.ve, s.vd, s.airspeed, s.roll,
                                                     s.pitch, s.throttle, s.seq] for s in ap.rec.samples],
                   reached=ap.rec.reached)
    _, track = cf.ap_track(raw)
    reached = dict(raw["reached"])
    # The helix ends where its last item completes (the last waypoint on the circle, or the
    # loiter item): the turning metrics stop there, before the run to the exit waypoint.
    return measure(track, centre, a, reached.get(exit_seq - 1), reached.get(exit_seq))


def measure(track, centre, a, t_leave, t_exit):
    x0 = cf.L1_X + 200.0
    t_in = next(s[0] for s in track if s[1] >= x0 and abs(s[2]) < 50)
    top = cf.ALT + a.rise
    swept, prev, radii, worst_dz, climb = 0.0, None, [], 0.0, 0.0
    total = 2 * math.pi * a.turns
    for s in track:
        if s[0] < t_in or (t_leave is not None and s[0] > t_leave):
            continue
        ang = math.atan2(s[2] - centre[1], s[1] - centre[0])
        if prev is not None:
            d = (ang - prev + math.pi) % (2 * math.pi) - math.pi
            swept += d
        prev = ang
        climb = max(climb, s[6])
        radii.append(math.hypot(s[1] - centre[0], s[2] - centre[1]))
        planned = cf.ALT + a.rise * min(max(swept, 0.0) / total, 1.0)
        worst_dz = max(worst_dz, abs(s[3] - planned))
    end_z = next((s[3] for s in track if t_exit is not None and s[0] >= t_exit), float("nan"))
    return dict(section_s=None if t_exit is None else round(t_exit - t_in, 1), turns=round(swept / (2 * math.pi), 2),
                radius_m=round(sum(radii) / max(len(radii), 1), 1), worst_dz_m=round(worst_dz, 1),
                max_climb_mps=round(climb, 2), exit_dz_m=round(end_z - top, 1))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rise", type=float, default=100.0)
    p.add_argument("--turns", type=float, default=2.0)
    p.add_argument("--radius", type=float, default=150.0)
    p.add_argument("--airspeed", type=float, default=22.0)
    p.add_argument("--instance", type=int, default=10)
    a = p.parse_args(argv)
    print(f"helix: {a.turns:g} turns of {a.radius:g} m, rise {a.rise:g} m, {a.airspeed:g} m/s EAS; then {EXIT_M:g} m")
    print("| variant | entry to exit s | turns flown | mean radius m | worst height error m | steepest climb m/s "
          "| height error at exit m |")
    print("|---|---|---|---|---|---|---|")
    for i, kind in enumerate(("waypoints", "loiter_turns", "loiter_to_alt")):
        m = fly(kind, a, a.instance + i)
        print(f"| {kind} | {m['section_s']} | {m['turns']} | {m['radius_m']} | {m['worst_dz_m']} | "
              f"{m['max_climb_mps']} | {m['exit_dz_m']} |", flush=True)


if __name__ == "__main__":
    main()
