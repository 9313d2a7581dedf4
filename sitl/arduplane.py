#!/usr/bin/env python3
"""Start one real ArduPlane SITL per [[uav]] of a mission file, get each airborne and
loitering through its mission position at its course, and keep them flying for a GCS.

    sitl/.venv/bin/python sitl/arduplane.py MISSION.toml --gcs udp:127.0.0.1:PORT [--speedup 10]

stdout: one `airborne UAV sysid=N ...` line per aircraft as it becomes ready, then a line
`ready` once all are airborne and loitering; progress on stderr (and JSON lines in --log).
Runs until SIGINT/SIGTERM (or its parent dies), then kills every ArduPlane it started and
removes their temporary directories (also on failure).

Exit codes: 0 stopped on request; 1 an aircraft failed to get ready (or an ArduPlane
died); 2 bad input (mission file, flags); 3 no ArduPlane binary or defaults file (the
message says how to get one: ARDUPLANE_BIN, or ~/.local/share/rendezvous/arduplane/ holding
an ArduPlane 4.5.6 SITL built as ArduPilot's SITL documentation says).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from rendezvous_sitl import harness  # noqa: E402


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="arduplane.py", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mission", help="rendezvous mission file (TOML)")
    p.add_argument("--gcs", required=True, metavar="udp:HOST:PORT",
                   help="the GCS under test: every aircraft's SERIAL1 is a udpclient to it")
    p.add_argument("--speedup", type=float, default=10.0, help="simulated seconds per wall second (default 10)")
    p.add_argument("--instance-base", type=int, default=0, metavar="N",
                   help="aircraft i runs as -I N+i (TCP 5760+10(N+i), ...) (default 0)")
    p.add_argument("--bin", metavar="PATH", help="ArduPlane SITL binary (default $ARDUPLANE_BIN, else "
                                                 "~/.local/share/rendezvous/arduplane/arduplane)")
    p.add_argument("--defaults", metavar="PATH", help="plane.parm (default $ARDUPLANE_DEFAULTS, else next to the binary)")
    p.add_argument("--uav", action="append", metavar="ID", help="only these UAVs (repeatable; default all)")
    p.add_argument("--wind-speed", type=float, metavar="M_S", help="SIM_WIND_SPD (m/s)")
    p.add_argument("--wind-dir", type=float, default=0.0, metavar="DEG",
                   help="SIM_WIND_DIR, degrees the wind comes from (default 0)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="extra ArduPlane parameter for every aircraft (repeatable)")
    p.add_argument("--ready-timeout", type=float, default=900.0, metavar="SIM_S",
                   help="simulated seconds each aircraft may take to get ready (default 900)")
    p.add_argument("--keep-dirs", action="store_true", help="keep the temporary directories (logs, eeprom)")
    p.add_argument("--log", metavar="FILE", help="append JSON-line events (state, status texts) here")
    return p


def parse_params(items: list[str]) -> dict:
    out = {}
    for it in items:
        name, eq, value = it.partition("=")
        name = name.strip()
        if not eq or not name or not name.replace("_", "").isalnum() or not name[0].isalpha():
            raise harness.UsageError(f"--param {it!r}: expected NAME=VALUE")
        try:
            float(value)
        except ValueError:
            raise harness.UsageError(f"--param {it!r}: the value must be a number") from None
        out[name.upper()] = value.strip()
    return out


def main(argv=None) -> int:
    harness.die_with_parent(signal.SIGTERM)  # parent gone -> SIGTERM -> normal cleanup
    a = parser().parse_args(argv)
    stop = {"sig": None}

    def on_signal(signum, _frame):
        stop["sig"] = signum

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGHUP, on_signal)
    try:
        params = parse_params(a.param)
        wind = (a.wind_speed, a.wind_dir) if a.wind_speed is not None else None
        h = harness.Harness(a.mission, a.gcs, speedup=a.speedup, instance_base=a.instance_base, binary=a.bin,
                            defaults=a.defaults, params=params, wind=wind, keep_dirs=a.keep_dirs, log=a.log,
                            uavs=a.uav, ready_timeout_sim=a.ready_timeout)
    except harness.NoBinary as e:
        print(f"arduplane: {e}", file=sys.stderr)
        return harness.EXIT_NO_BINARY
    except harness.UsageError as e:
        print(f"arduplane: {e}", file=sys.stderr)
        return harness.EXIT_USAGE
    try:
        return h.run(lambda: stop["sig"] is not None)
    finally:
        h.cleanup()


if __name__ == "__main__":
    sys.exit(main())
