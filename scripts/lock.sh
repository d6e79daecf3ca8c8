#!/usr/bin/env bash
# Regenerate requirements.lock: the exact, hash-checked set of pyproject.toml's dependencies and all
# its extras for CPython 3.11 on Linux x86_64, which scripts/setup.sh (and so CI) installs.
#   scripts/lock.sh                          # after editing pyproject.toml: versions already locked stay
#   scripts/lock.sh --upgrade-package rich   # move one package (or --upgrade: all of them)
# Run it on a machine whose pip finds the CPU torch wheel (this project's machines: a wheel folder in
# pip's configuration; elsewhere EVL_TORCH_INDEX=https://download.pytorch.org/whl/cpu). tests/test_lock.py
# (scripts/check_lock.py) fails when the lock disagrees with pyproject.toml or holds a CUDA torch.
set -euo pipefail
cd "$(dirname "$0")/.."
LOCK_PYTHON=3.11
UV_VERSION=0.13.15
tool=${TMPDIR:-/tmp}/evl-bench-uv-$UV_VERSION
if [ ! -x "$tool/bin/uv" ]; then
  python3 -m venv "$tool"
  "$tool/bin/python" -m pip install -q "uv==$UV_VERSION" "packaging>=24"
fi
# uv does not read pip's configuration: hand it the indexes and wheel folders pip is configured with.
args=()
for u in $(python3 -m pip config get global.extra-index-url 2>/dev/null) ${PIP_EXTRA_INDEX_URL:-}; do
  args+=(--extra-index-url "$u")
done
for f in $(python3 -m pip config get global.find-links 2>/dev/null) ${PIP_FIND_LINKS:-}; do
  args+=(--find-links "$f")
done
if [ -n "${EVL_TORCH_INDEX:-}" ]; then args+=(--extra-index-url "$EVL_TORCH_INDEX"); fi
out=$(mktemp)
[ -f requirements.lock ] && cp requirements.lock "$out"  # uv keeps the versions of the file it writes
"$tool/bin/uv" pip compile pyproject.toml --all-extras --generate-hashes --quiet \
  --python-version "$LOCK_PYTHON" --python-platform x86_64-manylinux_2_28 \
  --index-strategy unsafe-best-match --custom-compile-command scripts/lock.sh \
  "${args[@]}" "$@" -o "$out"
{ echo "# python: $LOCK_PYTHON (CPython, Linux x86_64; scripts/setup.sh checks it)"; grep -v '^# python: ' "$out"; } >requirements.lock
rm -f "$out"
"$tool/bin/python" scripts/check_lock.py
