#!/usr/bin/env bash
# Builds and installs orthofuse into a temporary prefix, then configures and
# builds docs/sample-project against it with find_package(orthofuse) and runs
# it (C++ batch, C++ streaming, C API) on the bundled sample flight.
# Usage: scripts/build_sample_project.sh [BUILD_DIR] [WORK_DIR]
#   BUILD_DIR  an existing orthofuse build dir to reuse (only the installed
#              targets are (re)built); default: a fresh Release build in WORK_DIR
#   WORK_DIR   where the prefix, the sample build and its outputs go;
#              default: a temp dir removed at exit
# ctest runs it against the current build (test sample_project).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${1:-}"
work="${2:-}"
if [ -z "$work" ]; then
  work="$(mktemp -d)"
  trap 'rm -rf "$work"' EXIT
fi
mkdir -p "$work"
gen=()
command -v ninja >/dev/null && gen=(-G Ninja)
if [ -z "$build" ]; then
  build="$work/orthofuse-build"
  cmake -S "$here" -B "$build" "${gen[@]}" -DCMAKE_BUILD_TYPE=Release -DORTHOFUSE_BUILD_TESTS=OFF \
    -DORTHOFUSE_BUILD_BENCH=OFF
fi
# Only what `cmake --install` copies: the library archives and the CLI.
cmake --build "$build" -j2 --target orthofuse_api orthofuse
prefix="$work/prefix"
rm -rf "$prefix"
cmake --install "$build" --prefix "$prefix" >/dev/null
echo "installed orthofuse into $prefix"

sample_build="$work/sample-build"
rm -rf "$sample_build"
cmake -S "$here/docs/sample-project" -B "$sample_build" "${gen[@]}" -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_PREFIX_PATH="$prefix" >/dev/null
cmake --build "$sample_build" -j2

flight="$here/data_samples/road24/flight"
out="$work/sample-out"
rm -rf "$out"
"$sample_build/orthofuse_sample" "$flight" "$out/batch"
"$sample_build/orthofuse_sample" "$flight" "$out/stream" --stream
"$sample_build/orthofuse_sample_c" "$flight" "$out/c"
for d in batch stream c; do
  test -s "$out/$d/ortho.tif" || { echo "build_sample_project: no $out/$d/ortho.tif" >&2; exit 1; }
done
echo "build_sample_project: sample project built against the installed package and ran"
