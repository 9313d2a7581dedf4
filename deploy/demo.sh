#!/usr/bin/env bash
# The main job, end to end: three simulated fixed-wing aircraft (the pymavlink SITL stubs)
# for missions/paper-3uav.toml, and `rendezvous fly`, which waits for them, plans from their
# live telemetry, uploads and verifies the missions, starts them together, follows them and
# reports the arrivals. The plan, its picture and the logs land in out/demo/.
# Ctrl-C stops everything; no process is left behind.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
mission="${1:-missions/paper-3uav.toml}"
speedup="${SPEEDUP:-10}"
out=out/demo
bash deploy/bootstrap.sh
cargo build --release --quiet
mkdir -p "$out"
rm -f "$out/fly.log" "$out/sitl.jsonl"

fly_pid=""; sitl_pid=""
cleanup() {
  trap - EXIT INT TERM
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
# The stubs fly the paper's point mass (their default, ArduPlane's own guidance, cannot fly the
# planner's inclined turns and loops yet): STUB_GUIDANCE=ap to see what ArduPlane would do.
sitl/.venv/bin/python sitl/launch.py "$mission" --gcs "udp:127.0.0.1:$port" --speedup "$speedup" \
  --log "$out/sitl.jsonl" -- --guidance "${STUB_GUIDANCE:-paper3d}" >"$out/sitl.log" 2>&1 &
sitl_pid=$!
tail -n +1 -f --pid="$fly_pid" "$out/fly.log" &
status=0
wait "$fly_pid" || status=$?
fly_pid=""
sleep 0.2
echo "demo: plan $out/plan.json, picture $out/plan.svg, arrival report $out/report.json, stub log $out/sitl.jsonl"
exit "$status"
