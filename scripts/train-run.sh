#!/usr/bin/env bash
# One shipped kind of run: `scripts/train-run.sh ALGO SITE SEED OUT`.
# A DAgger warm start over the site's three team sizes (OUT-warm, its
# teacher chosen on validation seeds), then ALGO on the site's default team
# from it, anchored by the teacher's cross-entropy (OUT). The run is written
# to OUT.partial-run and moved to OUT when it is complete, so an interrupted
# run never stands in for a finished one. EPISODES (default 400) sets the
# training episodes. Needs the release trainer (cargo build --release -p trainer).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ $# -ne 4 ]; then
  echo "usage: scripts/train-run.sh ALGO SITE SEED OUT" >&2
  exit 2
fi
algo=$1 site=$2 seed=$3 out=$4
EPISODES=${EPISODES:-400}
warm=$out-warm
rm -rf "$warm" && ./target/release/trainer warm-start --algo "$algo" --scenario "$site" \
  --iterations 4 --episodes 3 --epochs 8 --seed "$seed" --out "$warm"
teacher=$(sed -n '1s/.*teacher \([a-z-]*\)$/\1/p' "$warm/warm-start.txt")
echo "-- $algo $site seed $seed: training (teacher $teacher)"
rm -rf "$out.partial-run"
./target/release/trainer train --algo "$algo" --scenario "$site" \
  --episodes "$EPISODES" --init "$warm/actor.float" --critic-only-rounds 20 \
  --teacher "$teacher" --imitation 1.0 --seed "$seed" --out "$out.partial-run"
rm -f "$out.partial-run/checkpoint.bin"
rm -rf "$out" && mv "$out.partial-run" "$out"
