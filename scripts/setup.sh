#!/usr/bin/env bash
# Creates .venv with torch_ssgi and the extras named in $1 (default "test"), torch pinned by constraints.txt.
# On a machine without a Vulkan driver, installs Mesa's software one (lavapipe) when run as root, so the
# wgpu path can run without a GPU; likewise g++ where no C++ compiler exists (strategy="native"), and
# libLLVM 19 for the 'render' extra's Mitsuba LLVM variant.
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

# The 'render' extra (Mitsuba 3): drjit's LLVM variant needs libLLVM 19 (drjit 1.5 aborts with LLVM 14/15);
# torch_ssgi.render finds it and sets DRJIT_LIBLLVM_PATH, else falls back to the slower scalar variant.
case ",${extras}," in
  *,render,*|*,test,*)
    llvm19=""
    for lib in /usr/lib/*-linux-gnu/libLLVM.so.19* /usr/lib/*-linux-gnu/libLLVM-19.so* /usr/lib/llvm-19/lib/libLLVM*.so*; do
      if [ -e "$lib" ]; then llvm19="$lib"; fi
    done
    if [ -z "$llvm19" ]; then
      if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
        echo "== installing libLLVM 19 for Mitsuba's LLVM variant (torch_ssgi.render)"
        apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libllvm19 >/dev/null \
          || echo "== libllvm19 not installable here: torch_ssgi.render uses Mitsuba's scalar variant (slower)"
      else
        echo "== no libLLVM 19 found: torch_ssgi.render uses Mitsuba's scalar variant (install libllvm19 for ~2x speed)"
      fi
    fi
    ;;
esac

if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip 2>&1 | grep -v "^WARNING: Location" || true
# constraints.txt pins torch to the CPU wheel this project's machines carry on disk.
.venv/bin/python -m pip install -q -c constraints.txt -e ".[${extras}]" 2>&1 | grep -v "^WARNING: Location" || true
.venv/bin/python -c "import torch, torch_ssgi; print('torch', torch.__version__, '| torch_ssgi', torch_ssgi.__version__)"
