#!/usr/bin/env bash
# Sets up .venv (see setup.sh) and runs the demo on the built-in default scene, writing into demo_out/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh wgpu
exec .venv/bin/torch-ssgi demo --out demo_out "$@"
