#!/usr/bin/env bash
# Makes every shipped weight and the result tables:
#  1. the imitation weights (models/imitation: a GRU fitted to P_j, an actor
#     fitted to assignment-guard; kept as a reference, no longer a warm start);
#  2. the GRU predictor (runtime/models/gru.bin), rebuilt into the runtime;
#  3. per site and algorithm a DAgger warm start over the site's three team
#     sizes (models/<site>-<algo>-warm), its teacher chosen on validation
#     seeds (MADDPG: assignment; P-MADDPG: assignment or assignment-guard);
#  4. MADDPG and P-MADDPG on each site's default team from that warm start,
#     anchored by the teacher's cross-entropy (models/<site>-<algo>);
#  5. the storage actors embedded in the runtime, and the comparison with
#     the baselines on all nine configurations over held-out seeds 0..50
#     (models/results.md);
#  6. P-MADDPG's and MADDPG's training seeds 2 and 3 on each site's default team
#     (scripts/seeds.sh: models/seeds, about 60 minutes; SKIP_SEEDS=1 skips);
#  7. the ablation ladder of the prediction on each site's default team
#     (scripts/ladder.sh: models/ladder, about 40 minutes; SKIP_LADDER=1
#     skips).
# Prints the time of each stage. About 2 to 2.5 hours on 2 cores (docs/RESULTS.md).
# SKIP_PREDICTOR=1 keeps the shipped imitation weights and GRU (stages 1-2,
# about 15 minutes) and starts at stage 3.
set -euo pipefail
cd "$(dirname "$0")/.."
EPISODES=${EPISODES:-400}
. scripts/common.sh
cargo build --release -p trainer
if [ -z "${SKIP_PREDICTOR:-}" ]; then
  stage "imitation weights"
  ./target/release/trainer imitate --out models/imitation
  stage "GRU predictor"
  ./target/release/trainer train-predictor --episodes 4 --epochs 24 --out runtime/models
  # The runtime embeds gru.bin: rebuild so that training sees the new predictor.
  cargo build --release -p trainer
fi
for site in storage factory airport; do
  for algo in maddpg p-maddpg; do
    stage "$algo $site: warm start and training"
    EPISODES=$EPISODES scripts/train-run.sh "$algo" "$site" 1 "models/$site-$algo"
  done
done
cp models/storage-p-maddpg/actor.tflite runtime/models/actor.tflite
cp models/storage-maddpg/actor.tflite runtime/models/actor-maddpg.tflite
cargo build --release -p trainer
stage "evaluation"
{
  for site in storage factory airport; do
    ./target/release/trainer eval --scenario "$site" --maddpg "models/$site-maddpg" \
      --p-maddpg "models/$site-p-maddpg" --seeds 50 --markdown
  done
} > models/results.md
if [ -z "${SKIP_SEEDS:-}" ]; then
  stage "training seeds 2 and 3"
  scripts/seeds.sh
fi
if [ -z "${SKIP_LADDER:-}" ]; then
  stage "ablation ladder"
  scripts/ladder.sh
fi
stage "done"
cat models/results.md
