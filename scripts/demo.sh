#!/usr/bin/env bash
# README demo: installs what is missing, builds (Release), then runs the whole
# pipeline (orthofuse run) on the bundled sample flight
# data_samples/road24/flight, writing out/ (ortho.tif, dtm.tif,
# trajectory.txt, prior_trajectory.txt, prior_sigmas.csv, sparse/, points.ply,
# report.json, report.html).
# Usage: scripts/demo.sh [OUT_DIR]
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="${1:-$here/out}"
bash "$here/scripts/setup.sh"
bin="$here/build/tools/orthofuse/orthofuse"
flight="$here/data_samples/road24/flight"
"$bin" info "$flight"
# fuse -> radar DTM -> features -> prior-guided matching -> SfM -> DTM + SfM points -> ortho
"$bin" run "$flight" "$out"
echo "demo outputs in $out:"
ls -l "$out"
