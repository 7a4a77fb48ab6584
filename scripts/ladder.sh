#!/usr/bin/env bash
# The ablation ladder of P-MADDPG's prediction on each site's default team:
# the rungs between MADDPG (no prediction) and the shipped P-MADDPG (GRU),
# each its own warm start and run (training seed 1, made as
# scripts/reproduce.sh makes the shipped runs), evaluated on held-out seeds
# 0..50 paired against `assignment`, against MADDPG and against the rung
# below (models/ladder/results.md):
#   none      MADDPG (models/<site>-maddpg)
#   belief    the team's belief about unseen incidents, no P_j at t+1
#   analytic  the belief and Eq. Pj over the vehicle's view
#   GRU       the belief and the GRU (models/<site>-p-maddpg)
#   true      the belief and the true P_j (full information, a reference)
# Needs the shipped runs of reproduce.sh. About 40 minutes on 2 cores.
# SKIP_TRAINING=1 evaluates the runs there are.
# SITES (default all three) says which sites to train; the evaluation
# covers every site.
set -euo pipefail
cd "$(dirname "$0")/.."
EPISODES=${EPISODES:-400}
SITES=${SITES:-"storage factory airport"}
RUNGS="p-maddpg-belief p-maddpg-analytic p-maddpg-true"
. scripts/common.sh
cargo build --release -p trainer
mkdir -p models/ladder
if [ -z "${SKIP_TRAINING:-}" ]; then
  for site in $SITES; do
    for algo in $RUNGS; do
      stage "$algo $site: warm start and training"
      EPISODES=$EPISODES scripts/train-run.sh "$algo" "$site" 1 "models/ladder/$site-$algo"
    done
  done
fi
stage "evaluation"
{
  for site in storage factory airport; do
    team=$(default_team "$site")
    runs=()
    for algo in $RUNGS; do runs+=(--run "models/ladder/$site-$algo"); done
    echo "### $site $team"
    echo
    ./target/release/trainer eval --scenario "$site" --teams "$team" --maddpg "models/$site-maddpg" \
      --p-maddpg "models/$site-p-maddpg" "${runs[@]}" --seeds 50 --markdown
    echo
  done
} > models/ladder/results.md
stage "done"
grep -E "^###|int8( \(full information\))? - (maddpg|p-maddpg)" models/ladder/results.md
