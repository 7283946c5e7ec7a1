#!/usr/bin/env bash
# README demo: installs what is missing, builds (Release), then runs orthofuse
# on the bundled sample flight data_samples/road24/flight, writing out/.
# Usage: scripts/demo.sh [OUT_DIR]
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="${1:-$here/out}"
bash "$here/scripts/setup.sh"
bin="$here/build/tools/orthofuse/orthofuse"
flight="$here/data_samples/road24/flight"
mkdir -p "$out"
"$bin" info "$flight"
"$bin" run "$flight" "$out"
echo "demo outputs in $out:"
ls -l "$out"
