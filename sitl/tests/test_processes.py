"""The real programs over loopback UDP: one stub, and the launcher with two (each ~1-2 s)."""

import json
import math
import os
import re
import select
import signal
import socket
import subprocess
import sys
import time

from rendezvous_sitl import geo
from rendezvous_sitl.mav import Codec, mavlink as C

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DATA = os.path.join(HERE, "tests", "data", "two_uavs.toml")


class Gcs:
    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.codec = Codec(255, 190)
        self.peers = {}  # sysid -> address

    def recv(self, timeout):
        r, _, _ = select.select([self.sock], [], [], timeout)
        if not r:
            return []
        data, addr = self.sock.recvfrom(65535)
        msgs = self.codec.decode(data)
        for m in msgs:
            self.peers[m.get_srcSystem()] = addr
        return msgs

    def wait_for(self, pred, timeout=5.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for m in self.recv(end - time.monotonic()):
                if pred(m):
                    return m
        raise AssertionError("timed out")

    def send(self, sysid, msg):
        self.sock.sendto(self.codec.encode(msg), self.peers[sysid])

    def close(self):
        self.sock.close()


def test_one_stub_flies_an_uploaded_mission(tmp_path):
    gcs = Gcs()
    log = tmp_path / "events.jsonl"
    p = subprocess.Popen([sys.executable, os.path.join(HERE, "stub.py"), "--sysid", "3", "--position", "0", "0", "100",
                          "--heading", "0", "--airspeed", "20", "--gcs", f"udp:127.0.0.1:{gcs.port}", "--speedup", "40",
                          "--gps-delay", "0.5", "--log", str(log), "--quiet"])
    try:
        hb = gcs.wait_for(lambda m: m.get_type() == "HEARTBEAT")
        assert hb.get_srcSystem() == 3 and hb.get_srcComponent() == 1
        gcs.wait_for(lambda m: m.get_type() == "GPS_RAW_INT" and m.fix_type == 3)
        o = geo.Origin(-35.363262, 149.165237, 584.0)
        lat, lon, _ = o.enu_to_geodetic(0.0, 300.0, 100.0)
        items = [C.MAVLink_mission_item_int_message(3, 1, 0, 0, 16, 0, 1, 0, 0, 0, 0,
                                                    round(o.lat * 1e7), round(o.lon * 1e7), 584.0, 0),
                 C.MAVLink_mission_item_int_message(3, 1, 1, 6, 16, 0, 1, 0, 3.0, 0, 0,
                                                    round(lat * 1e7), round(lon * 1e7), 100.0, 0)]
        gcs.send(3, C.MAVLink_mission_count_message(3, 1, 2, 0))
        while True:
            m = gcs.wait_for(lambda m: m.get_type() in ("MISSION_REQUEST", "MISSION_ACK"))
            if m.get_type() == "MISSION_ACK":
                assert m.type == 0
                break
            gcs.send(3, items[m.seq])
        gcs.send(3, C.MAVLink_command_long_message(3, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
        assert gcs.wait_for(lambda m: m.get_type() == "COMMAND_ACK" and m.command == 400).result == 0
        gcs.send(3, C.MAVLink_command_long_message(3, 1, 176, 0, 1, 10, 0, 0, 0, 0, 0))
        assert gcs.wait_for(lambda m: m.get_type() == "COMMAND_ACK" and m.command == 176).result == 0
        r = gcs.wait_for(lambda m: m.get_type() == "MISSION_ITEM_REACHED", timeout=10)
        assert r.seq == 1
    finally:
        p.send_signal(signal.SIGTERM)
        assert p.wait(5) == 0
        gcs.close()
    events = [json.loads(line) for line in log.read_text().splitlines()]
    (ev,) = [e for e in events if e["event"] == "item_reached"]
    assert ev["seq"] == 1 and ev["dist_m"] <= 3.0 and math.dist(ev["enu"], [0, 300, 100]) < 4.0
    assert events[-1]["event"] == "exit"


def test_launcher_starts_one_stub_per_uav_and_stops_them(tmp_path):
    gcs = Gcs()
    log = tmp_path / "events.jsonl"
    p = subprocess.Popen([sys.executable, os.path.join(HERE, "launch.py"), DATA, "--gcs", f"udp:127.0.0.1:{gcs.port}",
                          "--speedup", "10", "--log", str(log), "--", "--gps-delay", "0.5", "--quiet"],
                         stderr=subprocess.PIPE, text=True)
    pids = []
    try:
        line = p.stderr.readline()
        pids = [int(x) for x in re.findall(r"pid (\d+)", line)]
        assert len(pids) == 2, line
        pos, offset = {}, {}
        end = time.monotonic() + 8
        while len(pos) < 2 and time.monotonic() < end:
            for m in gcs.recv(0.5):
                if m.get_type() == "GLOBAL_POSITION_INT" and m.lat != 0:
                    pos[m.get_srcSystem()] = m
                    offset[m.get_srcSystem()] = m.time_boot_ms - time.time() * 10_000  # speedup 10
        assert set(pos) == {11, 12}
        # one simulated clock for both (the launcher's start is their epoch): no start skew
        assert abs(offset[11] - offset[12]) < 400, offset
        assert gcs.peers[11] != gcs.peers[12]  # each its own source port
        o = geo.Origin(-35.363262, 149.165237, 584.0)
        e, n, u = o.geodetic_to_enu(pos[11].lat / 1e7, pos[11].lon / 1e7, pos[11].alt / 1000)
        # alpha starts at (-500, 0, 100) heading 45 deg at 22 m/s
        assert abs(math.degrees(math.atan2(e + 500, n)) - 45.0) < 1.0 and abs(u - 100.0) < 0.1
        assert pos[11].hdg == 4500 and pos[12].hdg == 31500
    finally:
        p.send_signal(signal.SIGTERM)
        assert p.wait(8) == 0
        gcs.close()
    for pid in pids:
        try:
            os.kill(pid, 0)
            alive = True
        except ProcessLookupError:
            alive = False
        assert not alive, f"stub {pid} still running"
    evs = [json.loads(line) for line in log.read_text().splitlines()]
    assert {e["uav"] for e in evs if e["event"] == "boot"} == {"alpha", "bravo"}
    assert sum(1 for e in evs if e["event"] == "exit") == 2


def test_upload_survives_a_lossy_link(tmp_path):
    gcs = Gcs()
    log = tmp_path / "events.jsonl"
    p = subprocess.Popen([sys.executable, os.path.join(HERE, "stub.py"), "--sysid", "4", "--gcs",
                          f"udp:127.0.0.1:{gcs.port}", "--speedup", "5", "--gps-delay", "0.2", "--drop", "0.25",
                          "--dup", "0.1", "--delay", "5", "--seed", "5", "--rerequest-ms", "100", "--log", str(log),
                          "--quiet"])
    try:
        gcs.wait_for(lambda m: m.get_type() == "HEARTBEAT")
        n = 12
        items = [C.MAVLink_mission_item_int_message(4, 1, i, 6, 16, 0, 1, 0, 5.0, 0, 0,
                                                    -353600000 + 1000 * i, 1491600000, 100.0, 0) for i in range(n)]
        gcs.send(4, C.MAVLink_mission_count_message(4, 1, n, 0))
        last, ack, end = None, None, time.monotonic() + 10
        invalid = 0
        progress = time.monotonic()
        while ack is None and time.monotonic() < end:
            msgs = gcs.recv(0.1)
            if time.monotonic() - progress > 0.4:
                # no protocol traffic for a while: COUNT, or the last item or its ACK, was lost
                progress = time.monotonic()
                if last is None:
                    gcs.send(4, C.MAVLink_mission_count_message(4, 1, n, 0))
                else:
                    gcs.send(4, items[last])
            for m in msgs:
                if m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
                    last, progress = m.seq, time.monotonic()
                    gcs.send(4, items[m.seq])
                elif m.get_type() == "MISSION_ACK":
                    if m.type == C.MAV_MISSION_INVALID_SEQUENCE:
                        invalid += 1  # duplicates: recoverable
                    elif m.type == C.MAV_MISSION_ERROR and last == n - 1:
                        ack = m  # the final ACK was lost: ArduPlane answers the repeated last item with ERROR
                    else:
                        ack = m
        # ArduPlane 4.5.6 has no opaque_id; after a lost final ACK the read-back decides
        assert ack is not None and ack.type in (C.MAV_MISSION_ACCEPTED, C.MAV_MISSION_ERROR) and ack.opaque_id == 0
        cnt = None
        for _ in range(20):  # the GCS drives a download and retries
            gcs.send(4, C.MAVLink_mission_request_list_message(4, 1, 0))
            try:
                cnt = gcs.wait_for(lambda m: m.get_type() == "MISSION_COUNT", timeout=0.3)
                break
            except AssertionError:
                pass
        assert cnt is not None and cnt.count == n
    finally:
        p.send_signal(signal.SIGTERM)
        assert p.wait(5) == 0
        gcs.close()
    ex = [json.loads(line) for line in log.read_text().splitlines()][-1]
    assert ex["event"] == "exit" and ex["mission_stats"]["uploads"] >= 1
    packets, dropped, _ = ex["link_stats"]["out"]
    assert dropped > 0 and packets > 20
