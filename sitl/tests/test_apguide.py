"""The stub's "ap" guidance against recordings of the real ArduPlane 4.5.6 SITL.

`tests/data/ap_golden.json` holds what ArduPlane flew on each case of
`tools/compare_flight.py` (straight, corners of 30-135 deg, discretised circles of 40-250 m
radius with 10-40 m chords and other L1 periods and airspeeds, climbs and descents of 5-30 %
at 20 and 25 m/s, DO_CHANGE_SPEED steps, a loiter, and a 7.6 km rendezvous-like path; each
calm and in a 5 m/s wind), recorded by `compare_flight.py record`. Here the stub flies each
case in-process from ArduPlane's recorded start state with the same mission items,
parameters and wind, and its waypoint times, end time, flown radius and cross-track error
must agree. No binary needed; `pytest --rerecord-ap` re-records the data first when the
binary is found (ARDUPLANE_BIN or ~/.local/share/rendezvous/arduplane), else that part is skipped.
"""

import json
import os
import sys
import warnings

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "tools"))

import compare_flight as cf  # noqa: E402

# Agreement asked of the stub, per case (ArduPlane itself repeats to ~0.1 s: its 10 Hz
# navigation tick and its sensor noise)
END_REL = 0.005  # end time: 0.5 % ...
END_ABS = 0.25  # ... or 0.25 s, whichever is larger
WP_ABS = 0.4  # each waypoint's crossing: 0.5 % or 0.4 s
RENDEZVOUS_ABS = 0.5  # the 7.6 km composite path: 0.5 s
RADIUS_ABS = 3.0  # flown radius of the circles, m
XTRACK_REL, XTRACK_ABS = 0.2, 3.0  # largest cross-track error (the corner swing), 20 % + 3 m
SPEED_SETTLE_ABS = 3.0  # s, DO_CHANGE_SPEED until within 0.5 m/s


def golden():
    with open(cf.GOLDEN) as f:
        return json.load(f)


@pytest.fixture(scope="session", autouse=True)
def rerecord(request):
    if not request.config.getoption("--rerecord-ap"):
        return
    from ap_sitl import find_binary
    if find_binary() is None:
        warnings.warn("--rerecord-ap: no ArduPlane SITL binary found (set ARDUPLANE_BIN): not re-recorded, "
                      "comparing with the committed data")
        return
    rc = cf.main(["record", "--jobs", "3", "--out", cf.GOLDEN])
    assert rc == 0, "re-recording failed (see stderr)"


CASES = [(r["name"], r["wind"]) for r in golden()["cases"]]


@pytest.mark.parametrize("name,wind", CASES, ids=[f"{n}-{'wind' if w else 'calm'}" for n, w in CASES])
def test_stub_flies_like_arduplane(name, wind):
    (rec,) = [r for r in golden()["cases"] if r["name"] == name and r["wind"] == wind]
    case = cf.cases()[name]
    stub, _ = cf.stub_one(case, rec)
    ap = rec["metrics"]
    end_tol = RENDEZVOUS_ABS if name == "composite" else max(END_ABS, END_REL * ap["end_s"])
    assert stub["end_s"] is not None, "the stub never reached the last waypoint"
    assert abs(stub["end_s"] - ap["end_s"]) <= end_tol, (stub["end_s"], ap["end_s"])
    for i, (a, s) in enumerate(zip(ap["cross_s"], stub["cross_s"])):
        if a is None:
            continue
        assert s is not None, f"waypoint {i}: never crossed by the stub"
        tol = RENDEZVOUS_ABS if name == "composite" else max(WP_ABS, END_REL * a)
        assert abs(s - a) <= tol, (i, s, a)
    assert abs(stub["xtrack_max_m"] - ap["xtrack_max_m"]) <= XTRACK_REL * ap["xtrack_max_m"] + XTRACK_ABS
    assert abs(stub["length_m"] - ap["length_m"]) <= 0.005 * ap["length_m"] + 2.0
    if "flown_radius_m" in ap:
        assert abs(stub["flown_radius_m"] - ap["flown_radius_m"]) <= RADIUS_ABS
    for a, s in zip(ap.get("speed_settle_s", []), stub.get("speed_settle_s", [])):
        assert a is not None and s is not None and abs(s - a) <= SPEED_SETTLE_ABS, (a, s)


def test_golden_data_covers_the_cases():
    names = {n for n, _ in CASES}
    assert names == set(cf.cases()), set(cf.cases()) ^ names
    assert all(w in (True, False) for _, w in CASES) and len(CASES) == 2 * len(names)
