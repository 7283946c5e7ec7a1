#!/usr/bin/env bash
# README demo: installs what is missing, builds (Release), then runs orthofuse
# on the bundled sample flight data_samples/road24/flight, writing out/
# (prior_trajectory.txt, prior_sigmas.csv, dtm.tif, ortho.tif).
# Usage: scripts/demo.sh [OUT_DIR]
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="${1:-$here/out}"
bash "$here/scripts/setup.sh"
bin="$here/build/tools/orthofuse/orthofuse"
flight="$here/data_samples/road24/flight"
mkdir -p "$out"
# The stages that exist today (the end-to-end 'orthofuse run' with matching
# and SfM is not built yet): GNSS/IMU priors, radar DTM, ortho over the DTM
# with the prior poses.
"$bin" info "$flight"
"$bin" fuse "$flight" "$out"
"$bin" terrain "$flight" "$out"
"$bin" ortho "$flight" "$out"
echo "demo outputs in $out:"
ls -l "$out"
