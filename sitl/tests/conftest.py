import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import pytest  # noqa: E402

from rendezvous_sitl.mav import Codec, mavlink  # noqa: E402

GCS_SYS, GCS_COMP = 255, 190


class Wire:
    """Passes messages GCS -> vehicle and back through real MAVLink 2 frames."""

    def __init__(self, sysid=1):
        self.gcs = Codec(GCS_SYS, GCS_COMP)
        self.veh = Codec(sysid, 1)

    def up(self, msg):
        (m,) = self.veh.decode(self.gcs.encode(msg))
        return m

    def down(self, msgs):
        out = []
        for msg in msgs:
            out.extend(self.gcs.decode(self.veh.encode(msg)))
        return out


@pytest.fixture
def wire():
    return Wire()


def item_int(seq, lat, lon, alt, command=16, frame=6, p1=0.0, p2=0.0, p3=0.0, p4=0.0, target=1):
    return mavlink.MAVLink_mission_item_int_message(
        target, 1, seq, frame, command, 0, 1, p1, p2, p3, p4,
        int(round(lat * 1e7)), int(round(lon * 1e7)), alt, 0)


def upload(veh, wire, items, now_ms=0, max_rounds=10000):
    """A well-behaved GCS: MISSION_COUNT, then answer every request; returns the final ACK."""
    out = []
    veh.handle(wire.up(mavlink.MAVLink_mission_count_message(veh.cfg.sysid, 1, len(items), 0)), now_ms)
    for _ in range(max_rounds):
        msgs = wire.down(veh.drain())
        reqs = [m for m in msgs if m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT")]
        acks = [m for m in msgs if m.get_type() == "MISSION_ACK"]
        if acks:
            return acks[-1]
        if not reqs:
            raise AssertionError(f"no request/ack: {msgs}")
        for r in reqs:
            veh.handle(wire.up(items[r.seq]), now_ms)
    raise AssertionError("upload did not finish")


def command(veh, wire, cmd, *params, now_ms=0):
    p = list(params) + [0.0] * (7 - len(params))
    veh.handle(wire.up(mavlink.MAVLink_command_long_message(veh.cfg.sysid, 1, cmd, 0, *p)), now_ms)
    acks = [m for m in wire.down(veh.drain()) if m.get_type() == "COMMAND_ACK" and m.command == cmd]
    assert acks, f"no COMMAND_ACK for {cmd}"
    return acks[-1].result


def fly(veh, seconds, dt=0.02, every=None):
    """Step the vehicle; returns (events, samples) where samples are per-step states
    (t, x, y, z, turn_rate, airspeed, bank, omega, theta, load)."""
    events, samples = [], []
    n = int(round(seconds / dt))
    for _ in range(n):
        veh.step(dt)
        veh.drain()
        s = veh.ac.state
        samples.append((veh.sim_t, s.x, s.y, s.z, s.turn_rate, s.airspeed, s.bank, s.omega, s.theta, s.load))
        events.extend(veh.events)
        veh.events.clear()
    return events, samples


def pytest_addoption(parser):
    parser.addoption("--rerecord-ap", action="store_true", default=False,
                     help="test_apguide.py: re-record the ArduPlane golden data with the SITL binary "
                          "(ARDUPLANE_BIN or ~/.local/share/rendezvous/arduplane; ~10 min, instances -I 10..12) before comparing")
