"""One scripted sequence of GCS exchanges against the stub and against ArduPlane 4.5.6, the
normalised replies compared (rendezvous_sitl/conformance.py says what is kept and why).

The stub is always compared with the golden transcript recorded once from the real binary
(tests/data/arduplane-4.5.6-conformance.json), so machines without the binary still check
the stub against ArduPlane's replies. Where the binary is found (ARDUPLANE_BIN or
~/.local/share/rendezvous/arduplane/) it also runs live (instance
ARDUPLANE_INSTANCE_BASE, default 0; ~25 s) and is compared with the golden file and with the
stub. CONFORMANCE_RECORD=1 rewrites the golden file from the live run.
"""

import json
import os

import pytest

from rendezvous_sitl import conformance, harness

GOLDEN = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "arduplane-4.5.6-conformance.json")
BASE = int(os.environ.get("ARDUPLANE_INSTANCE_BASE", "0"))


def golden_steps():
    with open(GOLDEN, encoding="utf-8") as f:
        return json.load(f)["steps"]


@pytest.fixture(scope="module")
def stub_steps():
    return conformance.run_stub(speedup=20.0)


def report(diffs):
    return "\n".join(diffs)


def test_stub_replies_like_arduplane(stub_steps):
    diffs = conformance.compare(golden_steps(), stub_steps)
    assert not diffs, "the stub differs from ArduPlane 4.5.6:\n" + report(diffs)


def test_golden_covers_the_protocol_facts_the_gcs_relies_on():
    """The golden file itself says what ArduPlane does (guards against recording nonsense)."""
    g = {s["step"]: s for s in golden_steps()}
    assert g["set_current_do_item_manual"]["events"]["current"][0][0] == 2  # a DO item: the next NAV item
    ev = g["set_current_do_item_auto"]["events"]
    assert ev["reached"] == [2, 4, 5]  # no report for DO 1 (take-off done first) nor WP 3 (slot overwritten)
    assert [t for _, t in ev["text"]][:3] == ["Mission: 1 ChangeSpeed", "Set airspeed 25 m/s", "Mission: 2 Takeoff"]
    assert g["mission_start_in_auto"]["ack"]["result"] == 0 and g["mission_start_in_auto"]["events"] == {}
    assert g["change_speed_manual"]["ack"]["result"] == 4
    assert g["change_speed_auto_50_above_max"]["ack"]["result"] == 4
    assert g["upload"]["requests"][0] == ["MISSION_REQUEST", 0] and g["upload"]["ack"]["opaque_id"] == 0
    assert {v for k, v in g["default_rates_ms"].items() if k != "step"} == {1000}
    assert g["param_read_by_name"]["params"]["MAV_SYSID"] is None
    assert g["param_read_by_name"]["params"]["WP_RADIUS"]["type"] == 4


def test_arduplane_live_matches_golden_and_stub(stub_steps):
    try:
        exe, defaults = harness.find_binary()
    except harness.NoBinary as e:
        pytest.skip(f"ArduPlane SITL not available: {e}")
    live = conformance.run_arduplane(exe, defaults, instance=BASE, speedup=10.0)
    if os.environ.get("CONFORMANCE_RECORD") == "1":
        with open(GOLDEN, encoding="utf-8") as f:
            doc = json.load(f)
        doc["steps"] = live
        with open(GOLDEN, "w", encoding="utf-8") as f:
            f.write(json.dumps(doc, indent=1) + "\n")
    diffs = conformance.compare(golden_steps(), live)
    assert not diffs, "live ArduPlane differs from the golden transcript:\n" + report(diffs)
    diffs = conformance.compare(live, stub_steps)
    assert not diffs, "the stub differs from live ArduPlane:\n" + report(diffs)
