#!/usr/bin/env python3
"""Start one SITL stub per [[uav]] of a mission file, each at its position and heading and
with its own UDP source port, all talking to one GCS address.

    python sitl/launch.py MISSION.toml --gcs udp:127.0.0.1:14550 --speedup 10 [--drop P ...]
    python sitl/launch.py MISSION.toml -- --wind-east 3   # extra flags for every stub

Ctrl-C / SIGTERM stops every child (SIGTERM, then SIGKILL after a grace period); the
children also die with the launcher (PR_SET_PDEATHSIG). Exits when the children have
exited: 0 if all exited 0 (or were stopped on request), else the first non-zero code
(the others are then stopped).
"""

from __future__ import annotations

import argparse
import ctypes
import os
import shlex
import signal
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from rendezvous_sitl import scenario  # noqa: E402


def _die_with_parent():
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


def parser():
    p = argparse.ArgumentParser(prog="launch.py", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mission", help="rendezvous mission file (TOML)")
    p.add_argument("--gcs", default="udp:127.0.0.1:14550", help="GCS address for every stub (default %(default)s)")
    p.add_argument("--gcs-for", action="append", default=[], metavar="ID=URL",
                   help="this UAV's own GCS address in place of --gcs, e.g. uav2=serial:/dev/ttyUSB1:57600 "
                        "or uav2=tcpin:127.0.0.1:5762 (repeatable)")
    p.add_argument("--args-for", action="append", default=[], metavar="ID=ARGS",
                   help="more stub.py flags for this UAV alone, e.g. 'uav2=--refuse-mode AUTO' (repeatable)")
    p.add_argument("--speedup", type=float, default=1.0, help="simulated seconds per wall second (default 1)")
    p.add_argument("--uav", action="append", metavar="ID", help="only these UAVs (repeatable; default all)")
    p.add_argument("--base-port", type=int, default=0,
                   help="UDP source port of the first stub, +1 for each next (default: ephemeral ports)")
    p.add_argument("--drop", type=float, default=0.0, help="packet loss probability on every link")
    p.add_argument("--dup", type=float, default=0.0, help="packet duplication probability")
    p.add_argument("--delay", type=float, default=0.0, metavar="MS", help="added latency, wall ms")
    p.add_argument("--seed", type=int, default=None, help="fault RNG seed; stub i gets SEED+i")
    p.add_argument("--log", metavar="FILE", help="every stub appends its JSON-line events here")
    p.add_argument("--duration", type=float, default=0.0, help="stubs exit after this many sim seconds")
    p.add_argument("--grace", type=float, default=3.0, help="seconds between SIGTERM and SIGKILL on stop")
    p.add_argument("--no-shared-clock", action="store_true",
                   help="let each stub's simulated clock start at 0 at its own start (default: all share "
                        "the launcher's start as epoch, --sim-epoch)")
    p.epilog = "Everything after a lone -- is passed to every stub.py unchanged."
    return p


def stub_commands(a) -> list[tuple[str, list[str]]]:
    mf = scenario.load(a.mission)
    uavs = [u for u in mf.uavs if not a.uav or u.id in a.uav]
    if a.uav:
        missing = set(a.uav) - {u.id for u in uavs}
        if missing:
            raise SystemExit(f"launch.py: no [[uav]] with id {', '.join(sorted(missing))}")
    if not uavs:
        raise SystemExit("launch.py: the mission file has no [[uav]]")
    own = {}
    for item in a.gcs_for:
        uav, sep, url = item.partition("=")
        if not sep or not url:
            raise SystemExit(f"launch.py: --gcs-for {item!r}: expected ID=URL")
        if uav not in {u.id for u in mf.uavs}:
            raise SystemExit(f"launch.py: --gcs-for {item!r}: no [[uav]] with id {uav}")
        own[uav] = url
    more = {}
    for item in a.args_for:
        uav, sep, args = item.partition("=")
        if not sep or uav not in {u.id for u in mf.uavs}:
            raise SystemExit(f"launch.py: --args-for {item!r}: expected ID=ARGS with the id of a [[uav]]")
        more.setdefault(uav, []).extend(shlex.split(args))
    cmds = []
    epoch = time.time()
    for i, u in enumerate(uavs):
        cmd = [sys.executable, os.path.join(HERE, "stub.py"), "--mission", a.mission, "--uav", u.id,
               "--gcs", own.get(u.id, a.gcs), "--speedup", repr(a.speedup)]
        if a.base_port:
            cmd += ["--source-port", str(a.base_port + i)]
        if a.drop:
            cmd += ["--drop", repr(a.drop)]
        if a.dup:
            cmd += ["--dup", repr(a.dup)]
        if a.delay:
            cmd += ["--delay", repr(a.delay)]
        if a.seed is not None:
            cmd += ["--seed", str(a.seed + i)]
        if a.log:
            cmd += ["--log", a.log]
        if a.duration:
            cmd += ["--duration", repr(a.duration)]
        if not a.no_shared_clock:
            cmd += ["--sim-epoch", repr(epoch)]
        cmd += a.extra + more.get(u.id, [])
        cmds.append((u.id, cmd))
    return cmds


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    extra = []
    if "--" in argv:
        i = argv.index("--")
        argv, extra = argv[:i], argv[i + 1:]
    a = parser().parse_args(argv)
    a.extra = extra
    cmds = stub_commands(a)
    stop = {"sig": None}

    def on_signal(signum, _frame):
        stop["sig"] = signum

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    children: list[tuple[str, subprocess.Popen]] = []
    for uid, cmd in cmds:
        children.append((uid, subprocess.Popen(cmd, preexec_fn=_die_with_parent)))
    print(f"launch: {len(children)} stubs -> {a.gcs}: " +
          ", ".join(f"{uid} (pid {p.pid})" for uid, p in children), file=sys.stderr, flush=True)
    code = 0
    try:
        while stop["sig"] is None:
            codes = [p.poll() for _, p in children]
            bad = [c for c in codes if c not in (None, 0)]
            if bad:
                code = bad[0]
                print(f"launch: a stub exited with {code}; stopping the others", file=sys.stderr, flush=True)
                break
            if all(c is not None for c in codes):
                return 0
            time.sleep(0.05)
    finally:
        for _, p in children:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + a.grace
        for _, p in children:
            try:
                p.wait(max(deadline - time.monotonic(), 0.01))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    return code  # a requested stop (signal) with clean children exits 0


if __name__ == "__main__":
    sys.exit(main())
