#!/usr/bin/env bash
# Creates .venv with torch_ssgi and the extras named in $1 (default "test"), torch pinned by constraints.txt.
# On a machine without a Vulkan driver, installs Mesa's software one (lavapipe) when run as root, so the
# wgpu path can run without a GPU; likewise g++ where no C++ compiler exists (strategy="native").
set -euo pipefail
cd "$(dirname "$0")/.."
extras="${1:-test}"

if ! ls /usr/share/vulkan/icd.d/lvp_icd*.json >/dev/null 2>&1 && ! ls /usr/share/vulkan/icd.d/*.json >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "== installing Mesa's software Vulkan driver (lavapipe) for the wgpu path"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq mesa-vulkan-drivers >/dev/null
  else
    echo "== no Vulkan driver found: wgpu tests will skip (install mesa-vulkan-drivers to run them)"
  fi
fi

# strategy="native" (and torch.compile on the CPU) build C++ with the host compiler.
if ! command -v c++ >/dev/null && ! command -v g++ >/dev/null && ! command -v clang++ >/dev/null; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "== installing a C++ compiler (g++) for strategy='native' and torch.compile"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq g++ >/dev/null
  else
    echo "== no C++ compiler found: strategy='native' tests will skip and torch.compile cannot run on the CPU (install g++)"
  fi
fi

if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip 2>&1 | grep -v "^WARNING: Location" || true
# constraints.txt pins torch to the CPU wheel this project's machines carry on disk.
.venv/bin/python -m pip install -q -c constraints.txt -e ".[${extras}]" 2>&1 | grep -v "^WARNING: Location" || true
.venv/bin/python -c "import torch, torch_ssgi; print('torch', torch.__version__, '| torch_ssgi', torch_ssgi.__version__)"
