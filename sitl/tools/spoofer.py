#!/usr/bin/env python3
"""A second sender claiming a vehicle's system id (a spoofer, or a misconfigured second
aircraft): HEARTBEATs as an ArduPlane in AUTO, from its own UDP port, to a GCS; it logs
every message it receives as a JSON line (`{"type": ...}`), so a test can check what the
GCS sent to it.

    python sitl/tools/spoofer.py --gcs 127.0.0.1:14550 --sysid 2 --log out/spoofer.jsonl
"""

import argparse
import json
import os
import socket
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--gcs", required=True, metavar="HOST:PORT")
    p.add_argument("--sysid", type=int, required=True)
    p.add_argument("--rate", type=float, default=4.0, help="heartbeats per second (default 4)")
    p.add_argument("--log", required=True, help="JSON lines of what it receives")
    p.add_argument("--duration", type=float, default=120.0, help="seconds, then exit")
    a = p.parse_args(argv)
    host, _, port = a.gcs.rpartition(":")
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.connect((host or "127.0.0.1", int(port)))
    sock.setblocking(False)
    mav = mavlink.MAVLink(None, srcSystem=a.sysid, srcComponent=1)
    end = time.monotonic() + a.duration
    next_hb = 0.0
    with open(a.log, "a", buffering=1) as log:
        while time.monotonic() < end:
            now = time.monotonic()
            if now >= next_hb:
                hb = mavlink.MAVLink_heartbeat_message(
                    mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                    mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 10,
                    mavlink.MAV_STATE_ACTIVE, 3)
                try:
                    sock.send(hb.pack(mav))
                except OSError:
                    pass
                next_hb = now + 1.0 / a.rate
            try:
                data = sock.recv(65535)
            except (BlockingIOError, InterruptedError):
                time.sleep(0.01)
                continue
            except OSError:
                time.sleep(0.01)
                continue
            try:
                msgs = mav.parse_buffer(data) or []
            except mavlink.MAVError:
                continue
            for m in msgs:
                log.write(json.dumps({"type": m.get_type()}) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
