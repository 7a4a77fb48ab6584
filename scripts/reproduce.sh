#!/usr/bin/env bash
# Fits the imitation warm start (models/imitation: the actor to the
# assignment-guard baseline, a GRU to P_j), trains the GRU predictor (into
# runtime/models/gru.bin), then MADDPG and
# P-MADDPG on each site's default team (warm-started from the imitation
# actor, P-MADDPG seeing the new predictor), embeds the storage P-MADDPG
# actor as the runtime's default (and the storage MADDPG actor beside it),
# and compares them with the baselines on
# all nine configurations over held-out seeds 0..50. Writes the run
# directories under models/ and the tables to models/results.md. About 30
# minutes on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
EPISODES=${EPISODES:-400}
cargo build --release -p trainer
./target/release/trainer imitate --out models/imitation
./target/release/trainer train-predictor --episodes 4 --epochs 24 --out runtime/models
# The runtime embeds gru.bin: rebuild so that training sees the new predictor.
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
cp models/storage-p-maddpg/actor.tflite runtime/models/actor.tflite
cp models/storage-maddpg/actor.tflite runtime/models/actor-maddpg.tflite
cargo build --release -p trainer
{
  for site in storage factory airport; do
    ./target/release/trainer eval --scenario "$site" --maddpg "models/$site-maddpg" \
      --p-maddpg "models/$site-p-maddpg" --seeds 50 --markdown
  done
} > models/results.md
cat models/results.md
