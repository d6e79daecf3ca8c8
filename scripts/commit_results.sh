#!/usr/bin/env bash
# Commit the result files together with the leaderboard generated from exactly those files, even while
# scripts/run_results.sh keeps appending: retry until no record arrived between regenerating and staging.
set -euo pipefail
cd "$(dirname "$0")/.."
for _ in 1 2 3 4 5; do
  .venv/bin/evl-bench leaderboard --results results --curves results/curves >/dev/null
  git add results
  if git diff --quiet -- results; then
    git commit -qm "${1:-results: accumulated episodes}" -- results && exit 0
    exit 0
  fi
  sleep 2
done
echo "results kept changing; try again" >&2
exit 1
