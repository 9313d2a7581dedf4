#!/usr/bin/env bash
# The main job, end to end: three simulated fixed-wing aircraft for missions/paper-3uav.toml,
# and `rendezvous fly`, which waits for them, plans from their live telemetry, uploads and
# verifies the missions, starts them together, follows them and reports the arrivals. The
# plan, its picture and the logs land in out/demo/.
#
#   bash deploy/demo.sh [--arduplane] [MISSION.toml]
#
# By default the aircraft are the pymavlink SITL stubs (sitl/launch.py). With --arduplane
# they are real ArduPlane 4.5.6 SITL instances (sitl/arduplane.py: airborne and loitering
# through each UAV's start position; needs ARDUPLANE_BIN or ~/.local/share/rendezvous/arduplane/arduplane,
# see sitl/README.md), on instances ${ARDUPLANE_INSTANCE_BASE:-0}.. . SPEEDUP (default 10)
# sets the simulation speed. Ctrl-C stops everything; no process is left behind.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
arduplane=0
mission=""
for arg in "$@"; do
  case "$arg" in
    --arduplane) arduplane=1 ;;
    -h|--help) sed -n '2,13p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    -*) echo "demo: unknown flag $arg (usage: deploy/demo.sh [--arduplane] [MISSION.toml])" >&2; exit 2 ;;
    *) [ -z "$mission" ] || { echo "demo: one mission file only" >&2; exit 2; }; mission="$arg" ;;
  esac
done
mission="${mission:-missions/paper-3uav.toml}"
[ -f "$mission" ] || { echo "demo: no mission file $mission" >&2; exit 2; }
speedup="${SPEEDUP:-10}"
out=out/demo
bash deploy/bootstrap.sh
py=sitl/.venv/bin/python
if [ "$arduplane" = 1 ]; then
  # fail early, with the harness's own explanation, when there is no ArduPlane binary
  "$py" - <<'PY' || exit 3
import sys
sys.path.insert(0, "sitl")
from rendezvous_sitl import harness
try:
    harness.find_binary()
except harness.NoBinary as e:
    sys.exit(f"demo: {e}")
PY
fi
cargo build --release --quiet
mkdir -p "$out"
rm -f "$out/fly.log" "$out/sitl.jsonl" "$out/sitl.log" "$out/arduplane.jsonl" "$out/arduplane.log"

fly_pid=""; sitl_pid=""
cleanup() {
  trap - EXIT INT TERM
  # the launcher and the harness stop (and clean up after) their own children on SIGTERM
  [ -n "$sitl_pid" ] && kill -TERM "$sitl_pid" 2>/dev/null || true
  [ -n "$fly_pid" ] && kill -TERM "$fly_pid" 2>/dev/null || true
  wait 2>/dev/null || true
}
trap cleanup EXIT
trap 'cleanup; exit 130' INT TERM

# The GCS listens on a port the OS chooses and names it on its first line.
target/release/rendezvous fly "$mission" --link udpin:127.0.0.1:0 \
  --json "$out/plan.json" --svg "$out/plan.svg" --report "$out/report.json" >"$out/fly.log" 2>&1 &
fly_pid=$!
port=""
for _ in $(seq 100); do
  port="$(sed -n 's/^listening on udpin:127\.0\.0\.1:\([0-9]*\)$/\1/p' "$out/fly.log" | head -n 1)"
  [ -n "$port" ] && break
  kill -0 "$fly_pid" 2>/dev/null || break
  sleep 0.1
done
if [ -z "$port" ]; then
  cat "$out/fly.log" >&2
  echo "demo: the GCS did not start" >&2
  exit 1
fi
if [ "$arduplane" = 1 ]; then
  # stdout: an `airborne ...` line per aircraft, then `ready`; progress and errors in arduplane.log
  "$py" sitl/arduplane.py "$mission" --gcs "udp:127.0.0.1:$port" --speedup "$speedup" \
    --instance-base "${ARDUPLANE_INSTANCE_BASE:-0}" --log "$out/arduplane.jsonl" >"$out/arduplane.log" 2>&1 &
  sitl_pid=$!
  sitl_log="$out/arduplane.log (events $out/arduplane.jsonl)"
else
  # The stubs are aircraft already in the air (armed), as `fly` requires, flying ArduPlane's
  # guidance (L1, TECS, EAS2TAS); STUB_GUIDANCE=paper3d flies the paper's point mass instead.
  "$py" sitl/launch.py "$mission" --gcs "udp:127.0.0.1:$port" --speedup "$speedup" \
    --log "$out/sitl.jsonl" -- --armed --guidance "${STUB_GUIDANCE:-ap}" >"$out/sitl.log" 2>&1 &
  sitl_pid=$!
  sitl_log="$out/sitl.jsonl"
fi
tail -n +1 -f --pid="$fly_pid" "$out/fly.log" &
status=0
wait "$fly_pid" || status=$?
fly_pid=""
sleep 0.2
if ! kill -0 "$sitl_pid" 2>/dev/null; then
  sitl_status=0
  wait "$sitl_pid" || sitl_status=$?
  sitl_pid=""
  if [ "$sitl_status" != 0 ]; then
    echo "demo: the aircraft exited with $sitl_status:" >&2
    tail -n 20 "${sitl_log%% *}" >&2
  fi
fi
echo "demo: plan $out/plan.json, picture $out/plan.svg, arrival report $out/report.json, aircraft log $sitl_log"
exit "$status"
