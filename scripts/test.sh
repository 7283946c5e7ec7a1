#!/usr/bin/env bash
# Installs what is missing, builds (Release) and runs the whole test suite.
# Usage: scripts/test.sh [ctest args...]
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/scripts/setup.sh"
cd "$here"
ctest --test-dir build --output-on-failure -j "$(nproc)" "$@"
