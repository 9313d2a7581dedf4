#!/usr/bin/env bash
# Runs every test: the Rust unit, property and integration tests (the end-to-end ones
# start the pymavlink SITL stubs), and the stubs' own Python tests.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
bash deploy/bootstrap.sh
cargo test --release --all-targets
if [ -d sitl/tests ] && [ -x sitl/.venv/bin/python ]; then
  sitl/.venv/bin/python -m pytest -q sitl/tests
fi
