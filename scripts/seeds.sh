#!/usr/bin/env bash
# The spread over training seeds of P-MADDPG and MADDPG on each site's
# default team: seeds 2 and 3 made exactly as scripts/reproduce.sh makes
# seed 1 (DAgger warm start, then the run), each evaluated on held-out seeds
# 0..50, paired against `assignment` and P-MADDPG against MADDPG of the
# same training seed (models/seeds/results.md). ALGOS (default both) says
# which algorithms to train; the evaluation needs both.
# About 60 minutes on 2 cores.
# SITES (default all three) says which sites to train; the evaluation
# covers every site.
set -euo pipefail
cd "$(dirname "$0")/.."
EPISODES=${EPISODES:-400}
SITES=${SITES:-"storage factory airport"}
SEEDS=${SEEDS:-"2 3"}
ALGOS=${ALGOS:-"p-maddpg maddpg"}
. scripts/common.sh
cargo build --release -p trainer
mkdir -p models/seeds
for site in $SITES; do
  for seed in $SEEDS; do
    for algo in $ALGOS; do
      stage "$algo $site seed $seed: warm start and training"
      EPISODES=$EPISODES scripts/train-run.sh "$algo" "$site" "$seed" \
        "models/seeds/$site-$algo-seed$seed"
    done
  done
done
stage "evaluation"
{
  for site in storage factory airport; do
    team=$(default_team "$site")
    for seed in $SEEDS; do
      echo "### $site $team, training seed $seed"
      echo
      ./target/release/trainer eval --scenario "$site" --teams "$team" --maddpg "models/seeds/$site-maddpg-seed$seed" \
        --p-maddpg "models/seeds/$site-p-maddpg-seed$seed" --seeds 50 --markdown
      echo
    done
  done
} > models/seeds/results.md
stage "done"
grep -E "^###|p-maddpg-int8 - " models/seeds/results.md
