#!/usr/bin/env bash
# Accumulate the committed benchmark results, resumably, in the order the project needs them:
# fixed-steps test for every baseline, then val, then fixed budget, then the perception-strategy
# variants of Tables 4/5 (val). Episodes go in chunks of 12 (3 houses x 4 starts on test) across all
# agents (the first test chunks are one house, 4 starts), so that an interrupted session leaves every
# agent with the same episodes (paired rows).
# Rerun it in the next session: finished chunks are dropped from the plan up front
# (scripts/pending_chunks.py) and finished episodes of a started chunk are skipped (--resume).
#   scripts/run_results.sh [WORKERS]
set -uo pipefail
cd "$(dirname "$0")/.."
mkdir -p runs
WORKERS=${1:-2}
BASELINES="random rotate bounce frontier space-filler"
VARIANTS="bounce-random-perception space-filler-random-perception"
plan() {  # task split agents chunk... -> one "task split agent chunk" line each, chunk-major
  local task=$1 split=$2 agents=$3; shift 3
  for chunk in "$@"; do
    for agent in $agents; do echo "$task $split $agent $chunk"; done
  done
}
{
  plan evl/FixedSteps-v0 test "$BASELINES" 0-3 4-7 8-11 12-23 24-35 36-47 48-59 60-71
  plan evl/FixedSteps-v0 val "$BASELINES" 0-10 11-21 22-32
  plan evl/FixedBudget-v0 test "$BASELINES" 0-11 12-23 24-35 36-47 48-59 60-71
  plan evl/FixedBudget-v0 val "$BASELINES" 0-10 11-21 22-32
  plan evl/FixedSteps-v0 val "$VARIANTS" 0-10 11-21 22-32
} > runs/results-plan.txt
.venv/bin/python scripts/pending_chunks.py --results results < runs/results-plan.txt > runs/results-todo.txt \
  || cp runs/results-plan.txt runs/results-todo.txt  # on any doubt run the whole plan (--resume skips)
echo "$(wc -l < runs/results-todo.txt) of $(wc -l < runs/results-plan.txt) chunks to run"
while read -r task split agent chunk; do
  .venv/bin/evl-bench run --agent "$agent" --task "$task" --split "$split" --episodes "$chunk" \
    --workers "$WORKERS" --resume --no-progress --results results < /dev/null \
    || echo "run failed: $agent $task $split $chunk"
  .venv/bin/evl-bench leaderboard --results results >/dev/null < /dev/null || true
done < runs/results-todo.txt
