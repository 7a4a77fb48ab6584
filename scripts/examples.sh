#!/usr/bin/env bash
# Runs the examples a user would: decode a recorded frame stream, replay one
# vehicle's runtime on a recorded mission (its answers must be the recorded
# ones, byte for byte; then its time part by part), and a HIL vehicle
# written outside the simulator (its run must end with every step answered).
set -euo pipefail
cd "$(dirname "$0")/.."
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT

cargo build -q -p sim-host --bin sim-host --example hil_vehicle
cargo build -q -p runtime --examples
sim=target/debug/sim-host
"$sim" record --scenario airport --seed 0 --out "$out/rec" >/dev/null

target/debug/examples/decode_frames "$out/rec/v0.in" | tail -n 1
target/debug/examples/decode_frames "$out/rec/v0.out" | tail -n 1
target/debug/examples/replay "$out/rec" 0
target/debug/examples/replay "$out/rec" 0 --parts 2 | tail -n 1

run="examples-$$"
"$sim" hil --scenario airport --agents 1 --incidents 2 --seed 0 --run "$run" \
  --attach --connect-s 60 >"$out/hil.txt" &
simulator=$!
target/debug/examples/hil_vehicle "$run" 0
wait "$simulator"
grep -q "vehicle 0: answered 180, corrected 0, missed 0" "$out/hil.txt" || {
  cat "$out/hil.txt" >&2
  echo "the example vehicle did not answer every step" >&2
  exit 1
}
echo "examples: all ran"
