#!/usr/bin/env python3
"""A minimal pymavlink GCS for trying the stubs without the daemon: listens on a UDP port,
waits for every aircraft of a plan JSON (`rendezvous plan ... --json`), uploads each one's
`mission_items` (answering MISSION_REQUEST / _INT, retrying on silence), arms, sets item 1
current and AUTO on all at once, then waits for the target and prints the arrival times
from the stubs' closest_approach events in their shared event log.

    python sitl/launch.py M.toml --gcs udp:127.0.0.1:14550 --speedup 10 --log /tmp/ev.jsonl &
    python sitl/tools/fly_plan.py PLAN.json --port 14550 --log /tmp/ev.jsonl
"""

import argparse
import json
import os
import select
import socket
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from rendezvous_sitl.mav import Codec, mavlink as C  # noqa: E402


class Gcs:
    def __init__(self, port):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(("127.0.0.1", port))
        self.codec = Codec(255, 190)
        self.peers = {}

    def recv(self, timeout):
        r, _, _ = select.select([self.sock], [], [], max(timeout, 0))
        if not r:
            return []
        data, addr = self.sock.recvfrom(65535)
        msgs = self.codec.decode(data)
        for m in msgs:
            self.peers[m.get_srcSystem()] = addr
        return msgs

    def send(self, sysid, msg):
        self.sock.sendto(self.codec.encode(msg), self.peers[sysid])

    def command(self, sysid, cmd, *p, timeout=3.0):
        p = list(p) + [0.0] * (7 - len(p))
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.send(sysid, C.MAVLink_command_long_message(sysid, 1, cmd, 0, *p))
            t = time.monotonic() + 0.3
            while time.monotonic() < t:
                for m in self.recv(t - time.monotonic()):
                    if m.get_type() == "COMMAND_ACK" and m.command == cmd and m.get_srcSystem() == sysid:
                        return m.result
        raise TimeoutError(f"no COMMAND_ACK {cmd} from {sysid}")

    def upload(self, sysid, items, timeout=30.0):
        n = len(items)
        end = time.monotonic() + timeout
        self.send(sysid, C.MAVLink_mission_count_message(sysid, 1, n, 0))
        last, progress = None, time.monotonic()
        while time.monotonic() < end:
            if time.monotonic() - progress > 0.5:
                progress = time.monotonic()
                if last is None:
                    self.send(sysid, C.MAVLink_mission_count_message(sysid, 1, n, 0))
                else:
                    self.send(sysid, items[last])
            for m in self.recv(0.05):
                if m.get_srcSystem() != sysid:
                    continue
                t = m.get_type()
                if t in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
                    last, progress = m.seq, time.monotonic()
                    self.send(sysid, items[m.seq])
                elif t == "MISSION_ACK" and m.type == C.MAV_MISSION_ACCEPTED:
                    return m
                elif t == "MISSION_ACK" and m.type == C.MAV_MISSION_ERROR and last == n - 1:
                    # the final ACK was lost and the last item re-sent: ArduPlane answers ERROR
                    return m
                elif t == "MISSION_ACK" and m.type != C.MAV_MISSION_INVALID_SEQUENCE:
                    raise RuntimeError(f"upload to {sysid} failed: {m}")
        raise TimeoutError(f"upload to {sysid} timed out")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("plan")
    ap.add_argument("--port", type=int, default=14550)
    ap.add_argument("--log", help="the stubs' shared --log file, for arrival times")
    ap.add_argument("--timeout", type=float, default=120.0, help="wall seconds to wait for the arrivals")
    a = ap.parse_args()
    plan = json.load(open(a.plan))
    uavs = {u["sysid"]: u for u in plan["uavs"]}
    gcs = Gcs(a.port)
    end = time.monotonic() + 30
    fixed = set()
    while fixed != set(uavs) and time.monotonic() < end:
        for m in gcs.recv(0.5):
            if m.get_type() == "GPS_RAW_INT" and m.fix_type >= 3:
                fixed.add(m.get_srcSystem())
    if fixed != set(uavs):
        sys.exit(f"no fix from {sorted(set(uavs) - fixed)}")
    for sysid, u in uavs.items():
        items = [C.MAVLink_mission_item_int_message(
            sysid, 1, it["seq"], it["frame"], it["command"], it["current"], it["autocontinue"], it["param1"],
            it["param2"], it["param3"], it["param4"], it["x"], it["y"], it["z"], 0) for it in u["mission_items"]]
        t0 = time.monotonic()
        ack = gcs.upload(sysid, items)
        print(f"{u['id']}: {len(items)} items uploaded in {time.monotonic() - t0:.2f} s, opaque_id {ack.opaque_id:#x}")
        assert gcs.command(sysid, C.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    targets = {}
    for sysid, u in uavs.items():
        targets[sysid] = max(i for i, it in enumerate(u["mission_items"]) if it["command"] == C.MAV_CMD_NAV_WAYPOINT)
        assert gcs.command(sysid, C.MAV_CMD_DO_SET_MISSION_CURRENT, 1) == 0
        assert gcs.command(sysid, C.MAV_CMD_DO_SET_MODE, 1, 10) == 0
    print("started; waiting for", {uavs[s]["id"]: f"item {t}" for s, t in targets.items()})
    reached = set()
    end = time.monotonic() + a.timeout
    while reached != set(uavs) and time.monotonic() < end:
        for m in gcs.recv(0.5):
            if m.get_type() == "MISSION_ITEM_REACHED" and targets.get(m.get_srcSystem()) == m.seq:
                reached.add(m.get_srcSystem())
    time.sleep(0.5)
    if a.log:
        evs = [json.loads(line) for line in open(a.log)]
        start = {}
        arrive = {}
        for e in evs:
            if e["event"] == "set_current" and e["sysid"] in uavs:
                start[e["sysid"]] = e["sim_time_s"]
            if e["event"] == "closest_approach" and targets.get(e["sysid"]) == e["seq"]:
                arrive[e["sysid"]] = e["at_sim_time_s"]
        for s in sorted(arrive):
            print(f"{uavs[s]['id']}: arrived at sim {arrive[s]:.3f} s ({arrive[s] - start.get(s, 0):.3f} s after its start)")
        if len(arrive) > 1:
            print(f"spread of arrival (shared sim clock): {max(arrive.values()) - min(arrive.values()):.3f} s; "
                  f"planned arrival {plan.get('mission_arrival_time_s', plan.get('arrival_time_s', float('nan'))):.3f} s after start")
    return 0 if reached == set(uavs) else 1


if __name__ == "__main__":
    sys.exit(main())
