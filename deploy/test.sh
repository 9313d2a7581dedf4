#!/usr/bin/env bash
# Runs every test: the Rust unit, property and integration tests (the end-to-end ones
# start the pymavlink SITL stubs; the service's start `rendezvous serve`), the systemd
# unit's check, and the stubs' own Python tests.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
bash deploy/bootstrap.sh
cargo test --release --all-targets
# The systemd unit, where systemd-analyze exists (a note otherwise).
bash deploy/verify-unit.sh
if [ -d sitl/tests ] && [ -x sitl/.venv/bin/python ]; then
  sitl/.venv/bin/python -m pytest -q -rs sitl/tests
fi
