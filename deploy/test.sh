#!/usr/bin/env bash
# Runs every test: the Rust unit, property and integration tests (the end-to-end ones
# start the pymavlink SITL stubs; the service's start `rendezvous serve`), the systemd
# unit's check, and the stubs' own Python tests.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
bash deploy/bootstrap.sh
# Three tests at a time at least: the end-to-end ones mostly wait on simulated flights (a
# flight keeps about a fifth of a 2-core machine busy), so on 2 cores a third thread
# overlaps them (e2e_sitl's nine tests about 170 -> 115 s) without starving the stubs.
cores="$(nproc 2>/dev/null || echo 2)"
export RUST_TEST_THREADS="${RUST_TEST_THREADS:-$(( cores > 3 ? cores : 3 ))}"
cargo test --release --all-targets
# The flight through a MAVProxy router, alone (it is #[ignore]d in the run above).
cargo test --release --test e2e_links -- --ignored
# The systemd unit, where systemd-analyze exists (a note otherwise).
bash deploy/verify-unit.sh
if [ -d sitl/tests ] && [ -x sitl/.venv/bin/python ]; then
  sitl/.venv/bin/python -m pytest -q -rs sitl/tests
fi
