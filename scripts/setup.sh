#!/usr/bin/env bash
# Idempotent set-up of evl-bench on a fresh Debian 12 / 13 machine (or any machine that already
# has a Vulkan ICD with Mesa >= 24). Creates .venv in the repository root and installs the project:
# exactly the hash-checked set in requirements.lock (runtime + every extra), then evl-bench itself.
#   scripts/setup.sh                  # runtime + dev/test dependencies, from requirements.lock
#   EVL_SKIP_APT=1 scripts/setup.sh   # skip system packages (e.g. non-root, already installed)
#   EVL_NO_LOCK=1 scripts/setup.sh    # pyproject.toml's ranges instead (another Python than the lock's)
#   EVL_TORCH_INDEX=https://download.pytorch.org/whl/cpu scripts/setup.sh
#                                     # where pip's configuration does not already find the CPU torch
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}

need_mesa() {
  # true when no lavapipe / Mesa >= 24 ICD is installed
  local v
  v=$(dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null || true)
  [ -z "$v" ] && return 0
  local major=${v%%.*}; major=${major#*:}
  [ "${major:-0}" -lt 24 ]
}

if [ "${EVL_SKIP_APT:-0}" != 1 ] && command -v apt-get >/dev/null 2>&1; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  if need_mesa || ! dpkg-query -W libvulkan1 >/dev/null 2>&1; then
    codename=$(. /etc/os-release && echo "${VERSION_CODENAME:-}")
    if [ "$codename" = bookworm ]; then
      # Debian 12's Mesa 22 lacks descriptorBindingPartiallyBound: SAPIEN needs Mesa >= 24.
      src=/etc/apt/sources.list.d/evl-bench-backports.sources
      if ! grep -rqs "bookworm-backports" /etc/apt/sources.list /etc/apt/sources.list.d/; then
        printf 'Types: deb\nURIs: http://deb.debian.org/debian\nSuites: bookworm-backports\nComponents: main\nSigned-By: /usr/share/keyrings/debian-archive-keyring.gpg\n' | $SUDO tee "$src" >/dev/null
      fi
      $SUDO apt-get update -qq
      DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq -t bookworm-backports mesa-vulkan-drivers libvulkan1 >/dev/null
    else
      $SUDO apt-get update -qq
      DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq mesa-vulkan-drivers libvulkan1 >/dev/null
    fi
  fi
  # OpenCV and SAPIEN need a few shared libraries that slim images lack;
  # bubblewrap is the agent sandbox of `evl-bench run` (evl_bench/agents/sandbox.py);
  # chromium and chromium-driver run the report's browser tests (tests/test_report_browser.py);
  # python3-venv makes .venv; scikit-fmm has no Linux wheel: pip builds it with g++ and Python's headers.
  for p in libgl1 libglib2.0-0 libegl1 bubblewrap chromium chromium-driver ca-certificates python3-venv \
    g++ python3-dev; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'ok installed' || MISSING="${MISSING:-} $p"
  done
  if [ -n "${MISSING:-}" ]; then
    $SUDO apt-get update -qq  # a fresh image's package lists may be empty
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq $MISSING >/dev/null
  fi
fi

if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip
pip_args=()
if [ -n "${EVL_TORCH_INDEX:-}" ]; then pip_args+=(--extra-index-url "$EVL_TORCH_INDEX"); fi
if [ "${EVL_NO_LOCK:-0}" = 1 ]; then
  # pyproject's ranges: the newest versions that fit (torch from PyPI is a CUDA build: README, "Install").
  .venv/bin/python -m pip install -q "${pip_args[@]}" -e ".[dev]"
else
  locked=$(sed -n 's/^# python: \([0-9.]*\).*/\1/p' requirements.lock)
  have=$(.venv/bin/python -c 'import sys; print("%d.%d" % sys.version_info[:2])')
  if [ "$have" != "$locked" ]; then
    echo "error: requirements.lock is for Python $locked and .venv has $have: run with PYTHON=python$locked (rm -r .venv first), or EVL_NO_LOCK=1 for pyproject's ranges" >&2
    exit 2
  fi
  # The lock pins torch's CPU build (+cpu); without --extra-index-url it comes from what pip is configured with.
  if ! .venv/bin/python -m pip install -q --require-hashes "${pip_args[@]}" -r requirements.lock; then
    echo "error: installing requirements.lock failed (above); if it is torch==...+cpu that pip cannot find, set EVL_TORCH_INDEX=https://download.pytorch.org/whl/cpu" >&2
    exit 1
  fi
  .venv/bin/python -m pip install -q --no-deps --no-build-isolation -e .
fi
# One OpenCV: older set-ups also had opencv-python-headless, whose cv2 files overlap opencv-python's
# (removing it deletes them, so opencv-python is reinstalled after).
if .venv/bin/python -m pip show -q opencv-python-headless >/dev/null 2>&1; then
  cv=$(.venv/bin/python -m pip show opencv-python | sed -n 's/^Version: //p')
  .venv/bin/python -m pip uninstall -q -y opencv-python-headless
  .venv/bin/python -m pip install -q --force-reinstall --no-deps "opencv-python==$cv"
fi
echo "evl-bench set up in $(pwd)/.venv"
