#!/usr/bin/env bash
# Regenerates data_samples/road24 (the flight the README demo runs on) with the
# simulator. Deterministic: the same command gives the same files.
# Usage: scripts/make_sample.sh [BUILD_DIR]   (default build/)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bin="${1:-$here/build}/tools/orthofuse/orthofuse"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
"$bin" simulate --scene road --seed 7 --frames 24 --frames-per-strip 12 --width 640 --height 360 \
  --radar-points 60 --rtk-float-s 4 --dropout-s 2 --jpeg-quality 88 --out "$tmp"
rm -rf "$here/data_samples/road24/flight"
mkdir -p "$here/data_samples/road24"
cp -r "$tmp/flight" "$here/data_samples/road24/flight"
echo "data_samples/road24/flight regenerated"
