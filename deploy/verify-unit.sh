#!/usr/bin/env bash
# `systemd-analyze verify` of deploy/rendezvous.service. verify also checks that ExecStart's
# binary exists: where rendezvous is not installed, a copy of the unit pointing at the
# built binary is verified instead (nothing is installed). Needs systemd-analyze (Debian
# package `systemd`); exits 0 with a note where it is missing.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if ! command -v systemd-analyze >/dev/null; then
  echo "verify-unit: systemd-analyze is missing (apt-get install systemd); not verified" >&2
  exit 0
fi
unit="$here/deploy/rendezvous.service"
if [ ! -x /usr/local/bin/rendezvous ]; then
  bin="$here/target/release/rendezvous"
  [ -x "$bin" ] || (cd "$here" && cargo build --release --quiet)
  tmp="$(mktemp -d)"
  trap 'rm -rf "$tmp"' EXIT
  sed "s|/usr/local/bin/rendezvous|$bin|" "$unit" > "$tmp/rendezvous.service"
  unit="$tmp/rendezvous.service"
fi
# verify exits 0 on many problems it only warns about: any output counts as a failure.
out="$(systemd-analyze verify "$unit" 2>&1)" || { echo "$out" >&2; exit 1; }
if [ -n "$out" ]; then
  echo "$out" >&2
  echo "verify-unit: systemd-analyze verify reported problems" >&2
  exit 1
fi
echo "verify-unit: rendezvous.service verified; $(systemd-analyze security --offline=yes "$unit" 2>/dev/null | tail -n 1)"
