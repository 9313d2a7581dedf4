#!/usr/bin/env python3
"""Print the facts the planner needs about how ArduPlane flies, as markdown tables: what
the ArduPlane 4.5.6 SITL binary flew (sitl/tests/data/ap_golden.json) and what the "ap"
model (apmodel.simulate, = src/plan/apmodel/) gives on a wider grid.

    sitl/.venv/bin/python sitl/tools/planner_facts.py > facts.md
"""

import json
import math
import os
import re
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))

import compare_flight as cf  # noqa: E402
from rendezvous_sitl.apmodel import ApParams, eas2tas, simulate  # noqa: E402

ORIGIN_ALT = 584.0
Z = 100.0
ALT_TOP = 200.0  # compare_flight's climbs: 100 m up from 100 m


def steady_radius(R, chord, eas=22.0, accept=0.0, **params):
    """Mean flown radius over the second of two turns of a discretised circle (as Rust's
    steady_circle_radius)."""
    p = ApParams(AIRSPEED_CRUISE=eas)
    for k, v in params.items():
        p.set(k, v)
    dth = 2.0 * math.asin(min(chord / (2.0 * R), 1.0))
    n = max(int(round(2 * math.pi / dth)), 3)
    dth = 2 * math.pi / n
    wps = [(0.0, 0.0, Z)] + [(R * math.sin(k * dth), R - R * math.cos(k * dth), Z) for k in range(1, 2 * n + 1)]
    r = simulate(wps, [accept], p, start=(-300.0, 0.0, Z, 90.0, eas), origin_alt=ORIGIN_ALT)
    t0 = r["events"][1 + n][1]
    d = [math.hypot(x, y - R) for t, x, y, *_ in r["samples"] if t >= t0]
    return sum(d) / len(d)


def corner(theta, eas=22.0, accept=2.0, leg=1000.0):
    """Extra time over the same polyline flown straight, and the swing outside, for one
    corner of `theta` deg between two `leg` m legs."""
    p = ApParams(AIRSPEED_CRUISE=eas)
    th = math.radians(theta)
    wps = [(0.0, leg, Z), (leg * math.sin(th), leg + leg * math.cos(th), Z)]
    r = simulate(wps, [accept], p, start=(0.0, -300.0, Z, 0.0, eas), origin_alt=ORIGIN_ALT)
    s = simulate([(0.0, 2 * leg, Z)], [accept], p, start=(0.0, -300.0, Z, 0.0, eas), origin_alt=ORIGIN_ALT)
    legs = [((0.0, -300.0), (0.0, leg)), ((0.0, leg), wps[1][:2])]
    swing = max(min(cf.seg_dist(x, y, a, b) for a, b in legs) for t, x, y, *_ in r["samples"])
    return r["duration_s"] - s["duration_s"], swing, r["length_m"] - s["length_m"]


def speed_step(v0, v1):
    p = ApParams(AIRSPEED_CRUISE=v1)
    r = simulate([(0.0, 8000.0, Z)], [2.0], p, start=(0.0, 0.0, Z, 0.0, v0), origin_alt=ORIGIN_ALT)
    s = r["samples"]
    within = next(t for i, (t, *_rest) in enumerate(s) if all(abs(u[4] - v1) <= 0.5 for u in s[i:i + 150]))
    ninety = next(t for t, x, y, z, e, b in s if abs(e - v0) >= 0.9 * abs(v1 - v0))
    return within, ninety


def climb(gradient, eas, rise=100.0):
    p = ApParams(AIRSPEED_CRUISE=eas)
    run = rise / gradient
    wps = [(0.0, 300.0, Z), (0.0, 300.0 + run, Z + rise), (0.0, 800.0 + run, Z + rise)]
    r = simulate(wps, [2.0], p, start=(0.0, -300.0, Z, 0.0, eas), origin_alt=ORIGIN_ALT)
    s = r["samples"]
    t1, t2 = r["events"][0][1], r["events"][1][1]
    seg = [x for x in s if t1 <= x[0] <= t2]
    rate = (seg[-1][3] - seg[0][3]) / (seg[-1][0] - seg[0][0])
    eas_min = min(x[4] for x in seg)
    z_at_top = r["events"][1][4]
    level = simulate([(0.0, 800.0 + run, Z)], [2.0], p, start=(0.0, -300.0, Z, 0.0, eas), origin_alt=ORIGIN_ALT)
    return rate, eas - eas_min, Z + rise - z_at_top, r["duration_s"] - level["duration_s"]


def main():
    doc = json.load(open(cf.GOLDEN))
    calm = {r["name"]: r for r in doc["cases"] if not r["wind"]}
    print("### 1. Discretised circles: steady radius flown (param2 = 0, NAVL1_PERIOD 15, damping 0.75)\n")
    print("ArduPlane 4.5.6 SITL, 22 m/s EAS (23.15 true) unless noted, calm / 5 m/s wind:\n")
    print("| R m | chord m | other | ArduPlane calm | ArduPlane wind | model |")
    print("|---|---|---|---|---|---|")
    circles = [(re.fullmatch(r"circle(\d+)c(\d+)(.*)", n), r) for n, r in calm.items()]
    for mt, r in sorted((c for c in circles if c[0]), key=lambda c: (int(c[0][1]), int(c[0][2]), c[0][3])):
        name, R, chord, other = mt[0], float(mt[1]), float(mt[2]), mt[3]
        params, eas, acc = {}, 22.0, 0.0
        if other == "p10":
            params["NAVL1_PERIOD"] = 10.0
        elif other == "d085":
            params["NAVL1_DAMPING"] = 0.85
        elif other.startswith("v"):
            eas = float(other[1:])
        elif other == "a2":
            acc = 2.0
        wind = [x for x in doc["cases"] if x["name"] == name and x["wind"]]
        m = steady_radius(R, chord, eas, acc, **params)
        print(f"| {R:.0f} | {chord:.0f} | {other or '-'} | {r['metrics'].get('flown_radius_m')} | "
              f"{wind[0]['metrics'].get('flown_radius_m') if wind else ''} | {m:.1f} |")
    print("\nModel, flown radius (m) by commanded radius and chord, 22 m/s EAS, period 15 s:\n")
    Rs = (40, 60, 80, 100, 150, 200, 250, 300, 400)
    print("| chord \\ R | " + " | ".join(str(R) for R in Rs) + " |")
    print("|---" * (len(Rs) + 1) + "|")
    for c in (10, 20, 30, 40):
        print(f"| {c} | " + " | ".join(f"{steady_radius(R, c):.0f}" if c < 1.5 * R else "-" for R in Rs) + " |")
    print("\nModel, flown radius (m), 20 m chords, by airspeed (EAS) and NAVL1_PERIOD:\n")
    print("| EAS, period \\ R | " + " | ".join(str(R) for R in Rs) + " |")
    print("|---" * (len(Rs) + 1) + "|")
    for eas in (16, 22, 28):
        for per in (10, 15, 20):
            print(f"| {eas} m/s, {per} s | " + " | ".join(f"{steady_radius(R, 20, eas, NAVL1_PERIOD=per):.0f}" for R in Rs) + " |")
    print("\n### 2. One corner, acceptance radius 2 m (two 1 km legs): extra time, swing outside\n")
    print("| angle | ArduPlane calm: extra s / swing m | model 16 m/s | model 22 m/s | model 28 m/s |")
    print("|---|---|---|---|---|")
    straight = calm["straight"]["metrics"]["end_s"]
    for th in (15, 30, 45, 60, 75, 90, 105, 120, 135, 150):
        ap = calm.get(f"corner{th}")
        aps = f"{ap['metrics']['end_s'] - straight:.2f} / {ap['metrics']['xtrack_max_m']:.0f}" if ap else ""
        cells = []
        for eas in (16.0, 22.0, 28.0):
            dt, sw, dl = corner(th, eas)
            cells.append(f"{dt:.2f} s / {sw:.0f} m / +{dl:.0f} m")
        print(f"| {th} | {aps} | " + " | ".join(cells) + " |")
    print("\n(model cells: extra time / swing outside the second leg / extra ground length)\n")
    print("### 3. Climbs and descents (TECS_CLMB_MAX = TECS_SINK_MAX = 5 m/s), 100 m at a gradient\n")
    print("| gradient | EAS | needed m/s | ArduPlane: climb m/s, height short at the top WP m | model: climb m/s | airspeed dip m/s | height short m | extra s vs level |")
    print("|---|---|---|---|---|---|---|---|")
    for g in (5, 10, 20, 30):
        for v in (20, 25):
            rate, dip, short, extra = climb(g / 100.0, float(v))
            ap = calm.get(f"climb{g}v{v}")
            aps = ""
            if ap:  # the climb leg: from the first test waypoint's crossing to the top one's
                cr, tr = ap["metrics"]["cross_s"], ap["track"]
                z = [(t, zz) for t, x, y, zz, *_ in tr if cr[1] <= t <= cr[2]]
                top = min(tr, key=lambda q: abs(q[0] - cr[2]))[3]
                aps = f"{(z[-1][1] - z[0][1]) / (z[-1][0] - z[0][0]):.2f}, {ALT_TOP - top:.1f}"
            need = v * eas2tas(684.0) * g / 100.0
            print(f"| {g} % | {v} | {need:.2f} | {aps} | {rate:.2f} | {dip:.2f} | {short:.1f} | {extra:.2f} |")
    print("\n### 4. DO_CHANGE_SPEED: seconds until the EAS stays within 0.5 m/s / reaches 90 % of the step\n")
    ap = calm["speed22to28to16"]["metrics"].get("speed_settle_s")
    print(f"ArduPlane: 22 -> 28: {ap[0]} s, 28 -> 16: {ap[1]} s (within 0.5 m/s).\n")
    print("| from -> to | model within 0.5 m/s | model 90 % |")
    print("|---|---|---|")
    for v0, v1 in ((22, 16), (22, 18), (22, 20), (22, 24), (22, 26), (22, 28), (16, 22), (28, 22)):
        a, b = speed_step(float(v0), float(v1))
        print(f"| {v0} -> {v1} | {a:.1f} | {b:.1f} |")
    print(f"\nTrue airspeed = EAS x EAS2TAS: {eas2tas(684.0):.4f} at 684 m AMSL (SITL home 584 m + 100 m), "
          f"{eas2tas(100.0):.4f} at 100 m, {eas2tas(1500.0):.4f} at 1500 m.")


if __name__ == "__main__":
    main()
