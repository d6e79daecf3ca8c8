#!/usr/bin/env bash
# Pack the committed leaderboard's six agents as challenge submissions and evaluate them on a round,
# the host's side of round 1 (docs/submitting.md, "Challenge rounds").
#
#   scripts/round_submissions.sh ROUND [WORKERS] [AGENT ...]
#
# Packs the five baselines (their plugin files; the helpers they import are evl-bench's own) and the
# RL agent (submissions/rl_agent.py with the shipped policy's files beside it) into $SUBMISSIONS
# (default /tmp/evl-submissions), then runs `evl-bench evaluate` on each, cheapest first, with the
# round's secret from $SECRET_FILE (default ~/.evl-bench/secrets/ROUND.secret) into $RESULTS
# (default results). An agent whose evaluation was interrupted is finished with --resume (it does
# not count again). AGENT names pick some of them (default: all six, in the order below).
set -euo pipefail
cd "$(dirname "$0")/.."
round=${1:?usage: scripts/round_submissions.sh ROUND [WORKERS] [AGENT ...]}
workers=${2:-2}
shift $(( $# >= 2 ? 2 : 1 ))
agents=("$@")
python=${PYTHON:-.venv/bin/python}  # the host's interpreter (PYTHON=/path/to/venv/bin/python)
# the RL agent's name: the shipped policy's, sampled actions (what submissions/rl_agent.py plays)
rl=$("$python" -c 'import json; print(json.load(open("evl_bench/rl/weights/rl-agent/rl_meta.json"))["name"] + "-sampled")')
[ ${#agents[@]} -gt 0 ] || agents=("$rl" random rotate space-filler bounce frontier)
out=${SUBMISSIONS:-/tmp/evl-submissions}
secret=${SECRET_FILE:-$HOME/.evl-bench/secrets/$round.secret}
results=${RESULTS:-results}
evl() { "$python" -m evl_bench.cli "$@"; }
version=$("$python" -c 'import evl_bench; print(evl_bench.__version__)')
mkdir -p "$out"

pack() {  # name -> archive
    local name=$1 archive="$out/$1.tar.gz"
    [ -f "$archive" ] && return 0
    case $name in
        "$rl")
            local stage="$out/stage-rl"
            rm -rf "$stage" && mkdir -p "$stage"
            cp submissions/rl_agent.py "$stage/"
            cp evl_bench/rl/weights/rl-agent/{policy.zip,rl_meta.json,backbone.pt} "$stage/"
            evl submit "$stage/rl_agent.py" --name "$name" --version "$version" \
                --include policy.zip --include rl_meta.json --include backbone.pt -o "$archive" ;;
        random) evl submit baselines/random_agent.py:RandomAgent --name random --version "$version" -o "$archive" ;;
        rotate) evl submit baselines/rotate.py:RotateAgent --name rotate --version "$version" -o "$archive" ;;
        bounce) evl submit baselines/bounce.py:BounceAgent --name bounce --version "$version" -o "$archive" ;;
        frontier) evl submit baselines/frontier.py:FrontierAgent --name frontier --version "$version" -o "$archive" ;;
        space-filler) evl submit baselines/space_filler.py:SpaceFillerAgent --name space-filler --version "$version" -o "$archive" ;;
        *) echo "unknown agent $name" >&2; return 2 ;;
    esac
}

ledger="$results/challenges/$round/submissions.jsonl"
for name in "${agents[@]}"; do
    pack "$name"
    resume=()
    if [ -f "$ledger" ] && grep -q "\"name\": \"$name\"" "$ledger"; then resume=(--resume); fi
    echo "== $name $(date -u +%H:%M:%S) ${resume[*]:-}"
    evl evaluate "$out/$name.tar.gz" --round "$round" --secret-file "$secret" --results "$results" \
        --workers "$workers" --no-progress "${resume[@]}" || echo "!! $name: evaluate exited $?"
done
echo "== done $(date -u +%H:%M:%S)"
