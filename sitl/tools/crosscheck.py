#!/usr/bin/env python3
"""Flies a stub in-process through upload, download, commands and a mission, and has the
Rust `mavlink` 0.21 parser (tools/mavcheck) parse every kind of frame it sent; then decodes
the frames that crate writes. Needs `cargo build --release` in tools/mavcheck first."""

import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "tests"))

from conftest import Wire, item_int  # noqa: E402

from rendezvous_sitl.mav import Codec, MissionAck, MissionCount, mavlink as C  # noqa: E402
from rendezvous_sitl.vehicle import AUTO, Config, Vehicle  # noqa: E402

BIN = os.path.join(HERE, "mavcheck", "target", "release")


def frames_from_a_flight():
    veh = Vehicle(Config(sysid=7, start=(0, 0, 100), gps_delay_s=0.1))
    w, o, vc, frames = Wire(sysid=7), veh.origin, Codec(7), []
    its = [item_int(0, o.lat, o.lon, 0, frame=0, target=7)]
    for i in range(1, 4):
        lat, lon, _ = o.enu_to_geodetic(0, 300 * i, 100)
        its.append(item_int(i, lat, lon, 100.0, target=7))
    its.append(item_int(4, 0, 0, 0, command=178, frame=2, p2=22.0, target=7))

    def pump(msgs):
        frames.extend(vc.encode(m) for m in msgs)

    veh.handle(w.up(C.MAVLink_mission_count_message(7, 1, len(its), 0)), 0)
    for _ in range(10):
        out = veh.drain()
        pump(out)
        for m in out:
            if m.get_type() == "MISSION_REQUEST":
                veh.handle(w.up(its[m.seq]), 0)
    for m in [C.MAVLink_mission_request_list_message(7, 1, 0), C.MAVLink_mission_request_int_message(7, 1, 1, 0),
              C.MAVLink_mission_request_message(7, 1, 2, 0), C.MAVLink_param_request_list_message(7, 1),
              C.MAVLink_mission_request_int_message(7, 1, 99, 0),
              C.MAVLink_command_long_message(7, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0)]:
        veh.handle(w.up(m), 0)
    for _ in range(20):
        veh.step(0.02)
    veh.handle(w.up(C.MAVLink_command_long_message(7, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)), 0)
    veh.handle(w.up(C.MAVLink_command_long_message(7, 1, 176, 0, 1, AUTO, 0, 0, 0, 0, 0)), 0)
    for _ in range(3000):
        veh.step(0.02)
        pump(veh.drain())
    pump([MissionAck(255, 190, 0, 0, 0xFFFFFFFF), MissionCount(255, 190, 300, 0, 0x80000001)])
    by_id = {}
    for f in frames:
        by_id.setdefault(f[7] | f[8] << 8 | f[9] << 16, []).append(f)
    return [f for fs in by_id.values() for f in fs[:3] + fs[-2:]]


def main():
    frames = frames_from_a_flight()
    out = subprocess.run([os.path.join(BIN, "mavcheck")], input="\n".join(f.hex() for f in frames) + "\n",
                         capture_output=True, text=True, check=True).stdout.splitlines()
    bad = [line for line in out if not line.startswith("OK")]
    kinds = sorted({line.split()[3].split("(")[0] for line in out if line.startswith("OK")})
    print(f"stub -> rust: {len(out) - len(bad)}/{len(out)} frames parsed: {', '.join(kinds)}")
    for line in bad:
        print("  ", line)
    written = subprocess.run([os.path.join(BIN, "write")], capture_output=True, text=True, check=True).stdout.split()
    codec = Codec(1)
    msgs = [m for h in written for m in codec.decode(bytes.fromhex(h))]
    print(f"rust -> stub: {len(msgs)}/{len(written)} frames decoded, {codec.bad} bad")
    for m in msgs:
        print("  ", m)
    return 1 if bad or codec.bad or len(msgs) != len(written) else 0


if __name__ == "__main__":
    sys.exit(main())
