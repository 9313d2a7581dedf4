#!/usr/bin/env bash
# The main job: plan the paper mission and print the per-UAV tables.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
bash deploy/bootstrap.sh
cargo run --release -- plan missions/paper-3uav.toml --json out/paper-3uav.plan.json
