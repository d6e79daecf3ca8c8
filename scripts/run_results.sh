#!/usr/bin/env bash
# Accumulate the committed benchmark results, resumably, in the order the project needs them:
# fixed-steps test for every baseline, then val, then fixed budget, then the perception-strategy
# variants of Tables 4/5 (val). Episodes go in chunks of 12 (3 houses x 4 starts on test) across all
# agents (the first test chunks are one house, 4 starts), so that an interrupted session leaves every agent with the same episodes (paired rows).
# Rerun it in the next session: finished episodes are skipped (--resume).
#   scripts/run_results.sh [WORKERS]
set -uo pipefail
cd "$(dirname "$0")/.."
WORKERS=${1:-2}
BASELINES="random rotate bounce frontier space-filler"
VARIANTS="bounce-random-perception space-filler-random-perception"
run() {  # task split agents chunk...
  local task=$1 split=$2 agents=$3; shift 3
  for chunk in "$@"; do
    for agent in $agents; do
      .venv/bin/evl-bench run --agent "$agent" --task "$task" --split "$split" --episodes "$chunk" \
        --workers "$WORKERS" --resume --no-progress --results results || echo "run failed: $agent $task $split $chunk"
      .venv/bin/evl-bench leaderboard --results results >/dev/null || true
    done
  done
}
run evl/FixedSteps-v0 test "$BASELINES" 0-3 4-7 8-11 12-23 24-35 36-47 48-59 60-71
run evl/FixedSteps-v0 val "$BASELINES" 0-10 11-21 22-32
run evl/FixedBudget-v0 test "$BASELINES" 0-11 12-23 24-35 36-47 48-59 60-71
run evl/FixedBudget-v0 val "$BASELINES" 0-10 11-21 22-32
run evl/FixedSteps-v0 val "$VARIANTS" 0-10 11-21 22-32
