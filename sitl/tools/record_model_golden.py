#!/usr/bin/env python3
"""Write tests/data/autopilot_model_golden.json: the stub's "ap" model (apmodel.simulate) on a
few missions, for the Rust copy's agreement test (src/plan/apmodel/).

    sitl/.venv/bin/python sitl/tools/record_model_golden.py [--out FILE]
"""

import argparse
import json
import math
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from rendezvous_sitl.apmodel import ApParams, simulate  # noqa: E402

OUT = os.path.join(os.path.dirname(os.path.dirname(HERE)), "tests", "data", "autopilot_model_golden.json")


def circle(cx, cy, r, a0, a1, chord, z):
    n = max(int(round(abs(a1 - a0) * r / chord)), 2)
    return [(cx + r * math.sin(a0 + (a1 - a0) * k / n), cy + r * math.cos(a0 + (a1 - a0) * k / n), z)
            for k in range(1, n + 1)]


def missions():
    out = []
    out.append(dict(name="straight", waypoints=[(0, 2500, 100)], radii=[2.0], params={}, wind=(0, 0, 0)))
    out.append(dict(name="corner90", waypoints=[(0, 1000, 100), (1000, 1000, 100)], radii=[2.0], params={},
                    wind=(0, 0, 0)))
    out.append(dict(name="corner60_wp_radius", waypoints=[(0, 1000, 100), (866, 1500, 100), (866, 2500, 100)],
                    radii=[0.0], params={}, wind=(0, 0, 0)))
    ring = circle(150, 300, 150, -math.pi / 2, 1.5 * math.pi, 20.0, 100)
    out.append(dict(name="circle150c20", waypoints=[(0, 300, 100)] + ring + [(600, 300, 100)], radii=[0.0],
                    params={}, wind=(0, 0, 0)))
    out.append(dict(name="climb10_descent20_wind", waypoints=[(0, 300, 100), (0, 1300, 200), (0, 1800, 200),
                                                               (0, 2300, 100), (0, 2800, 100)],
                    radii=[2.0], params={}, wind=(3.0, -4.0, 0.0)))
    arc = circle(-200, 1000, 200, math.pi / 2, 0.0, 25.0, 120)
    out.append(dict(name="arc_left_period10_bank45", waypoints=[(0, 1000, 120)] + arc + [(-200, 2000, 120)],
                    radii=[0.0] * (len(arc) + 2), params={"NAVL1_PERIOD": 10.0, "ROLL_LIMIT_DEG": 45.0},
                    wind=(0, 0, 0)))
    out.append(dict(name="slow_climb_limited", waypoints=[(0, 600, 180), (600, 1200, 180)], radii=[2.0],
                    params={"AIRSPEED_CRUISE": 16.0, "TECS_CLMB_MAX": 3.0}, wind=(-2.0, 0.0, 0.0)))
    return out


def main(argv=None):
    a = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    a.add_argument("--out", default=OUT)
    args = a.parse_args(argv)
    docs = []
    for m in missions():
        p = ApParams()
        for k, v in m["params"].items():
            assert p.set(k, v), k
        start = (0.0, -400.0, m["waypoints"][0][2], 0.0, p.AIRSPEED_CRUISE)
        r = simulate(m["waypoints"], m["radii"], p, start=start, wind=m["wind"], dt=0.02, origin_alt=584.0)
        docs.append(dict(name=m["name"], waypoints=m["waypoints"], radii=m["radii"], params=m["params"],
                         wind=m["wind"], start=start, origin_alt=584.0, dt=0.02,
                         events=[[i, round(t, 4), round(x, 4), round(y, 4), round(z, 4), how, round(d, 4)]
                                 for i, t, x, y, z, how, d in r["events"]],
                         length_m=round(r["length_m"], 4), duration_s=round(r["duration_s"], 4)))
        print(f"{m['name']}: {len(r['events'])} waypoints, {r['duration_s']:.2f} s, {r['length_m']:.1f} m")
    with open(args.out, "w") as f:
        json.dump(dict(about="sitl/rendezvous_sitl/apmodel.py simulate(); written by sitl/tools/record_model_golden.py",
                       missions=docs), f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
