#!/usr/bin/env bash
# Trains MADDPG and P-MADDPG on each site's default team (warm-started from
# the imitation actor), then compares them with the baselines on all nine
# configurations over held-out seeds 0..50. Writes the run directories under
# models/ and the tables to models/results.md. About 17 minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
EPISODES=${EPISODES:-400}
cargo build --release -p trainer
for site in storage factory airport; do
  for algo in maddpg p-maddpg; do
    out=models/$site-$algo
    rm -rf "$out.partial-run"
    ./target/release/trainer train --algo "$algo" --scenario "$site" \
      --episodes "$EPISODES" --init models/imitation/actor.tflite \
      --critic-only-rounds 20 --out "$out.partial-run"
    rm -f "$out.partial-run/checkpoint.bin"
    rm -rf "$out" && mv "$out.partial-run" "$out"
  done
done
{
  for site in storage factory airport; do
    ./target/release/trainer eval --scenario "$site" --maddpg "models/$site-maddpg" \
      --p-maddpg "models/$site-p-maddpg" --seeds 50 --markdown
  done
} > models/results.md
cat models/results.md
