#!/usr/bin/env bash
# Builds a self-contained orthofuse executable (`ldd`: not a dynamic
# executable) into build-static/tools/orthofuse/orthofuse.
#
# Debian ships static archives (.a) for most of what orthofuse links (Ceres,
# SuiteSparse, glog, gflags, GeographicLib, libtiff, libgeotiff, image codecs)
# but not for OpenCV's dependencies, METIS, exiv2 or PROJ. This script fetches
# Debian's own source packages of those (`apt-get source`, deb-src enabled in
# /etc/apt/sources.list.d/orthofuse-deb-src.sources if missing), builds
# minimal static archives into third_party/build/ (git-ignored) and installs
# them into third_party/build/install/, then configures orthofuse with
# -DORTHOFUSE_STATIC=ON (scripts/cmake/StaticLink.cmake) and builds the orthofuse
# target. Every finished step leaves a stamp file, so a re-run reuses it.
# OpenCV takes ~15 min on 2 idle cores; run it niced on a shared machine.
#
# At the end it runs the README demo with the static binary and with the
# normal build's (build/tools/orthofuse/orthofuse, when built) and prints,
# per output file, whether they are identical (cmp; band checksums for the
# GeoTIFFs); exit status 1 when one differs.
#
# Usage: scripts/build_static.sh [--deps-only] [--only STEP] [--compare] [--jobs N] [--build-dir DIR]
#   --deps-only  build the third_party archives only, not orthofuse
#   --only STEP  build one third_party step (opencv, metis, exiv2 or proj) and stop
#   --compare    only compare the existing static binary with the normal build
#   --jobs N     parallel compile jobs (default: nproc)
#   --build-dir  orthofuse static build dir (default: build-static)
# Docs: docs/static.md.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build_dir="$here/build-static"
jobs="$(nproc)"
deps_only=0
compare_only=0
start_s=$SECONDS
only=""
while [ $# -gt 0 ]; do
  case "$1" in
    --deps-only) deps_only=1 ;;
    --only) only="$2"; shift ;;
    --jobs) jobs="$2"; shift ;;
    --build-dir) build_dir="$2"; shift ;;
    --compare) compare_only=1 ;;
    -h|--help) sed -n '2,27p' "$0"; exit 0 ;;
    *) echo "build_static.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
  shift
done

tp="$here/third_party/build"
src="$tp/src"
prefix="$tp/install"
stamps="$tp/stamps"
multiarch="$(gcc -print-multiarch)"
syslib="/usr/lib/$multiarch"
mkdir -p "$src" "$prefix" "$stamps"

log() { echo "build_static.sh: $*" >&2; }
die() { echo "build_static.sh: error: $*" >&2; exit 1; }
SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO="sudo"

# --- Debian packages the static link needs (beyond scripts/setup.sh's) ---
# Static archives of codecs and of what Ceres pulls, and the tools to unpack
# and build Debian source packages.
packages=(dpkg-dev libsqlite3-dev libexpat1-dev zlib1g-dev libbrotli-dev libunwind-dev
          libjpeg62-turbo-dev libpng-dev libwebp-dev libzstd-dev liblzma-dev libdeflate-dev
          libjbig-dev liblerc-dev libblas-dev liblapack-dev liblapacke-dev)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  log "installing ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# --- deb-src: apt-get source needs source indexes ---
ensure_deb_src() {
  if grep -rqsE '^(Types:.*deb-src|deb-src )' /etc/apt/sources.list /etc/apt/sources.list.d/; then
    return
  fi
  log "enabling deb-src (/etc/apt/sources.list.d/orthofuse-deb-src.sources)"
  local codename
  codename="$(. /etc/os-release && echo "$VERSION_CODENAME")"
  $SUDO tee /etc/apt/sources.list.d/orthofuse-deb-src.sources >/dev/null <<EOF
Types: deb-src
URIs: http://deb.debian.org/debian
Suites: $codename $codename-updates
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
EOF
  $SUDO apt-get update -qq
}

# fetch_source PKG: unpacks Debian's source package PKG (patches applied)
# into $src/PKG-VERSION and prints that directory.
fetch_source() {
  local pkg="$1" dir
  dir="$(find "$src" -maxdepth 1 -type d -name "$pkg-[0-9]*" | head -n1)"
  if [ -z "$dir" ]; then
    ensure_deb_src
    log "apt-get source $pkg"
    (cd "$src" && apt-get source -qq "$pkg" >&2)
    dir="$(find "$src" -maxdepth 1 -type d -name "$pkg-[0-9]*" | head -n1)"
    [ -n "$dir" ] || die "apt-get source $pkg left no $src/$pkg-*/"
  fi
  echo "$dir"
}

# Common CMake arguments of the third_party builds: static, Release,
# installed into $prefix, system libraries found as .a archives.
cmake_static=(-G Ninja -DCMAKE_BUILD_TYPE=Release -DBUILD_SHARED_LIBS=OFF
              -DCMAKE_POSITION_INDEPENDENT_CODE=ON -DCMAKE_INSTALL_PREFIX="$prefix"
              -DCMAKE_INSTALL_LIBDIR=lib -DCMAKE_PREFIX_PATH="$prefix")

# --- OpenCV: the six modules orthofuse uses, nothing optional ---
# Configured like Debian's libopencv (debian/rules of the source package and
# the "General configuration" block libopencv_core.so prints), wherever that
# changes computed pixels or numbers, so that both binaries give identical
# outputs (docs/static.md):
#  - CPU_BASELINE SSE2 without SSE3 (debian/rules) AND OpenCV's default
#    run-time dispatch list SSE4_1 SSE4_2 AVX FP16 AVX2 AVX512_SKX (Debian's
#    rules leave it at the default on amd64): the dispatched AVX2 / AVX-512
#    kernels (GaussianBlur, resize, cvtColor, matchTemplate, ...) round
#    differently from the SSE2 baseline ones, so a build without them gave a
#    different ortho.tif;
#  - Debian's compiler flags (dpkg-buildflags: -O2, not CMake's -O3; -g left
#    out, it changes no code) as CMAKE_{C,CXX}_FLAGS_RELEASE, like debian/rules;
#  - LAPACK on (WITH_LAPACK=ON in debian/rules): cv::solve / SVD / gemm go
#    through LAPACK / CBLAS, here the same ATLAS archives Ceres links
#    (scripts/cmake/static/FindBLAS.cmake: lapack, blas, f77blas, cblas, atlas; the
#    ATLAS liblapack.a calls ATL_* of libatlas.a) plus the static Fortran
#    runtime (lapacke.h from liblapacke-dev is only read for declarations).
# Debian's parallel framework is TBB (no static archive); pthreads here:
# OpenCV's parallel_for_ ranges give the same results either way.
opencv_release_flags="-O2 -fstack-protector-strong -Wformat -Werror=format-security -Wdate-time -D_FORTIFY_SOURCE=2 -DNDEBUG"
opencv_dispatch="SSE4_1;SSE4_2;AVX;FP16;AVX2;AVX512_SKX"
# The CPU lines (baseline, dispatch list as requested and as built) of the
# build information of the configured static OpenCV must equal those of
# Debian's libopencv_core.so (cv::getBuildInformation(), stored as text in
# both): a mismatch means different SIMD kernels, so different pixels.
opencv_cpu_lines() { grep -E "Baseline:|requested:|disabled:|Dispatched code generation:" | tr -s ' '; }
check_opencv_cpu_config() {
  local so ours theirs
  so="$(ls "$syslib"/libopencv_core.so.4* 2>/dev/null | head -n1)"
  if [ -z "$so" ]; then
    log "opencv: no Debian libopencv_core.so to compare the CPU configuration with (libopencv-dev not installed)"
    return
  fi
  ours="$(sed -n 's/^"\(.*\)\\n"$/\1/p' "$tp/opencv/modules/core/version_string.inc" | opencv_cpu_lines)"
  theirs="$(strings "$so" | sed -n '/CPU\/HW features:/,/C\/C++:/p' | opencv_cpu_lines)"
  if [ "$ours" != "$theirs" ]; then
    die "opencv: CPU configuration differs from Debian's $so:
--- static:
$ours
--- Debian:
$theirs"
  fi
  log "opencv: CPU baseline and dispatch list as Debian's $(basename "$so"):"
  echo "$ours" >&2
}

build_opencv() {
  local dir; dir="$(fetch_source opencv)"
  local gfortran quadmath
  gfortran="$(gcc -print-file-name=libgfortran.a)"
  quadmath="$(gcc -print-file-name=libquadmath.a)"
  [ -f "$gfortran" ] || die "no static libgfortran.a (apt-get install libgfortran-12-dev)"
  [ -f /usr/include/lapacke.h ] || die "no /usr/include/lapacke.h (apt-get install liblapacke-dev)"
  local args=("${cmake_static[@]}"
    -DBUILD_LIST=core,imgproc,features2d,flann,calib3d,imgcodecs
    -DCPU_BASELINE=SSE2 -DCPU_BASELINE_DISABLE=SSE3 "-DCPU_DISPATCH=$opencv_dispatch"
    "-DCMAKE_CXX_FLAGS_RELEASE=$opencv_release_flags" "-DCMAKE_C_FLAGS_RELEASE=$opencv_release_flags"
    -DBUILD_TESTS=OFF -DBUILD_PERF_TESTS=OFF -DBUILD_EXAMPLES=OFF -DBUILD_DOCS=OFF -DBUILD_INFO_SKIP_TIMESTAMP=ON
    -DBUILD_opencv_apps=OFF -DBUILD_JAVA=OFF -DBUILD_opencv_python2=OFF -DBUILD_opencv_python3=OFF
    -DBUILD_ZLIB=OFF -DBUILD_PNG=OFF -DBUILD_JPEG=OFF -DBUILD_TIFF=OFF -DBUILD_WEBP=OFF
    -DBUILD_OPENJPEG=OFF -DBUILD_JASPER=OFF -DBUILD_OPENEXR=OFF -DBUILD_PROTOBUF=OFF -DBUILD_ITT=OFF
    -DWITH_TBB=OFF -DWITH_IPP=OFF -DWITH_OPENCL=OFF -DWITH_OPENGL=OFF -DWITH_GDAL=OFF -DWITH_GDCM=OFF
    -DWITH_OPENEXR=OFF -DWITH_OPENJPEG=OFF -DWITH_JASPER=OFF -DWITH_WEBP=OFF -DWITH_FFMPEG=OFF
    -DWITH_GSTREAMER=OFF -DWITH_QT=OFF -DWITH_GTK=OFF -DWITH_VA=OFF -DWITH_VA_INTEL=OFF -DWITH_1394=OFF
    -DWITH_V4L=OFF -DWITH_PROTOBUF=OFF -DWITH_ITT=OFF -DWITH_CAROTENE=OFF
    -DWITH_LAPACK=ON -DOPENCV_LAPACK_FIND_PACKAGE_ONLY=ON "-DLAPACK_IMPL=LAPACK/Generic"
    "-DLAPACK_LIBRARIES=$syslib/liblapack.a;$syslib/libblas.a;$syslib/libf77blas.a;$syslib/libcblas.a;$syslib/libatlas.a;$gfortran;$quadmath;m"
    "-DLAPACK_INCLUDE_DIR=/usr/include;/usr/include/$multiarch" -DLAPACK_CBLAS_H=cblas.h
    -DLAPACK_LAPACKE_H=lapacke.h
    -DWITH_EIGEN=ON -DWITH_OPENMP=OFF -DWITH_PTHREADS_PF=ON -DWITH_ADE=OFF -DWITH_QUIRC=OFF
    -DWITH_IMGCODEC_HDR=ON -DWITH_IMGCODEC_SUNRASTER=ON -DWITH_IMGCODEC_PXM=ON -DWITH_IMGCODEC_PFM=ON
    -DWITH_PNG=ON -DWITH_JPEG=ON -DWITH_TIFF=ON -DOPENCV_GENERATE_PKGCONFIG=OFF
    -DZLIB_LIBRARY="$syslib/libz.a" -DZLIB_LIBRARY_RELEASE="$syslib/libz.a"
    -DPNG_LIBRARY="$syslib/libpng16.a" -DPNG_LIBRARY_RELEASE="$syslib/libpng16.a"
    -DJPEG_LIBRARY="$syslib/libjpeg.a" -DJPEG_LIBRARY_RELEASE="$syslib/libjpeg.a"
    -DTIFF_LIBRARY="$syslib/libtiff.a" -DTIFF_LIBRARY_RELEASE="$syslib/libtiff.a")
  # The stamp records the configuration: a changed one rebuilds from scratch
  # (a stale CMake cache would keep old CPU / LAPACK decisions).
  local want; want="$(printf '%s\n' "${args[@]}")"
  if [ -f "$stamps/opencv" ] && [ "$(cat "$stamps/opencv")" = "$want" ]; then
    log "opencv: reusing $prefix"; return
  fi
  if [ -f "$tp/opencv/CMakeCache.txt" ] && [ "$(cat "$tp/opencv/.ofs-args" 2>/dev/null)" != "$want" ]; then
    log "opencv: configuration changed, rebuilding $tp/opencv from scratch"
    rm -rf "$tp/opencv"
  fi
  rm -f "$stamps/opencv"
  log "opencv: configuring $dir"
  cmake -S "$dir" -B "$tp/opencv" "${args[@]}" >&2
  echo "$want" > "$tp/opencv/.ofs-args"
  grep -q "^#define HAVE_LAPACK" "$tp/opencv/cvconfig.h" ||
    die "opencv: LAPACK not detected (see $tp/opencv/CMakeFiles/CMakeError.log)"
  check_opencv_cpu_config
  log "opencv: building (-j$jobs)"
  cmake --build "$tp/opencv" -j "$jobs" >&2
  cmake --install "$tp/opencv" >&2
  echo "$want" > "$stamps/opencv"
}

# --- METIS (SuiteSparse's CHOLMOD, through Ceres) ---
build_metis() {
  [ -f "$stamps/metis" ] && { log "metis: reusing $prefix"; return; }
  local dir; dir="$(fetch_source metis)"
  log "metis: building $dir"
  # Debian's METIS CMakeLists hard-codes set(METIS_LIBRARY_TYPE SHARED):
  # switch it to STATIC (idempotent edit of the unpacked source).
  sed -i 's/set(METIS_LIBRARY_TYPE SHARED)/set(METIS_LIBRARY_TYPE STATIC)/' "$dir/CMakeLists.txt"
  cmake -S "$dir" -B "$tp/metis" -G Ninja -DCMAKE_BUILD_TYPE=Release -DSHARED=OFF \
    -DGKLIB_PATH="$dir/GKlib" -DCMAKE_POSITION_INDEPENDENT_CODE=ON \
    -DCMAKE_C_FLAGS="-fPIC -DIDXTYPEWIDTH=32 -DREALTYPEWIDTH=32" \
    -DCMAKE_INSTALL_PREFIX="$prefix" >&2
  cmake --build "$tp/metis" -j "$jobs" --target metis >&2
  mkdir -p "$prefix/lib" "$prefix/include"
  cp "$(find "$tp/metis" -name libmetis.a | head -n1)" "$prefix/lib/"
  cp "$dir/include/metis.h" "$prefix/include/"
  touch "$stamps/metis"
}

# --- exiv2 (photo metadata, sensor/) ---
build_exiv2() {
  [ -f "$stamps/exiv2" ] && { log "exiv2: reusing $prefix"; return; }
  local dir; dir="$(fetch_source exiv2)"
  log "exiv2: building $dir"
  cmake -S "$dir" -B "$tp/exiv2" "${cmake_static[@]}" \
    -DEXIV2_ENABLE_XMP=ON -DEXIV2_ENABLE_PNG=ON -DEXIV2_ENABLE_NLS=OFF -DEXIV2_ENABLE_WEBREADY=OFF \
    -DEXIV2_ENABLE_CURL=OFF -DEXIV2_ENABLE_BMFF=ON -DEXIV2_BUILD_SAMPLES=OFF -DEXIV2_BUILD_EXIV2_COMMAND=OFF \
    -DEXIV2_BUILD_UNIT_TESTS=OFF -DEXIV2_BUILD_DOC=OFF -DEXIV2_ENABLE_VIDEO=OFF \
    -DEXPAT_LIBRARY="$syslib/libexpat.a" -DZLIB_LIBRARY="$syslib/libz.a" -DZLIB_LIBRARY_RELEASE="$syslib/libz.a" \
    -DIconv_IS_BUILT_IN=ON >&2
  cmake --build "$tp/exiv2" -j "$jobs" >&2
  cmake --install "$tp/exiv2" >&2
  touch "$stamps/exiv2"
}

# --- PROJ (libgeotiff's coordinate operations) ---
# Only the library (not proj.db, whose generation is slow and which Debian's
# proj-data package installs), with its data directory compiled in as
# Debian's (/usr/share/proj), so both binaries find the same proj.db.
build_proj() {
  [ -f "$stamps/proj" ] && { log "proj: reusing $prefix"; return; }
  local dir; dir="$(fetch_source proj)"
  log "proj: building $dir"
  cmake -S "$dir" -B "$tp/proj" "${cmake_static[@]}" -DCMAKE_INSTALL_DATADIR=/usr/share \
    -DBUILD_TESTING=OFF -DBUILD_APPS=OFF -DBUILD_PROJSYNC=OFF -DENABLE_CURL=OFF -DENABLE_TIFF=OFF \
    -DSQLITE3_LIBRARY="$syslib/libsqlite3.a" >&2
  cmake --build "$tp/proj" -j "$jobs" --target proj >&2
  mkdir -p "$prefix/lib" "$prefix/include"
  cp "$(find "$tp/proj" -name libproj.a | head -n1)" "$prefix/lib/"
  for h in proj.h proj_experimental.h proj_constants.h proj_symbol_rename.h geodesic.h; do
    cp "$dir/src/$h" "$prefix/include/"
  done
  touch "$stamps/proj"
}

# compare_with_dynamic BIN: the README demo (`orthofuse run
# data_samples/road24/flight OUT`) with BIN and with the normal build; prints
# one line per output file. With all threads (the demo as README runs it)
# the rasters and trajectories; with --threads 1 (deterministic run to run:
# the normal build's sparse/images.txt and points.ply differ between two
# multi-threaded runs in their last digits) every file but the report.
compare_with_dynamic() {
  local bin="$1" dyn="$here/build/tools/orthofuse/orthofuse" flight="$here/data_samples/road24/flight"
  if [ ! -x "$dyn" ]; then
    log "compare: no normal build at $dyn, not compared"
    return 0
  fi
  local tmp status=0 threads f a b line
  tmp="$(mktemp -d)"
  for threads in 0 1; do
    "$bin" run --threads "$threads" "$flight" "$tmp/static$threads" >"$tmp/log" 2>&1 || { cat "$tmp/log" >&2; die "$bin run failed"; }
    "$dyn" run --threads "$threads" "$flight" "$tmp/dynamic$threads" >"$tmp/log" 2>&1 || { cat "$tmp/log" >&2; die "$dyn run failed"; }
    for f in $(cd "$tmp/dynamic$threads" && find . -type f ! -name 'report.*' | sed 's|^\./||' | sort); do
      if [ "$threads" = 0 ]; then
        case "$f" in ortho.tif|dtm.tif|trajectory.txt|prior_trajectory.txt|prior_sigmas.csv) ;; *) continue ;; esac
      fi
      a="$tmp/static$threads/$f"; b="$tmp/dynamic$threads/$f"
      if cmp -s "$a" "$b"; then line="identical"; else line="DIFFERS"; status=1; fi
      if [[ "$f" == *.tif ]] && command -v gdalinfo >/dev/null && [ -f "$a" ]; then
        line="$line (band checksums static $(gdalinfo -checksum "$a" | sed -n 's/.*Checksum=//p' | paste -sd/)"
        line="$line, normal $(gdalinfo -checksum "$b" | sed -n 's/.*Checksum=//p' | paste -sd/))"
      fi
      echo "compare: run --threads $threads: $f: $line"
    done
  done
  rm -rf "$tmp"
  return "$status"
}

if [ "$compare_only" -eq 1 ]; then
  compare_with_dynamic "${ORTHOFUSE_STATIC_BIN:-$build_dir/tools/orthofuse/orthofuse}"
  exit $?
fi
if [ -n "$only" ]; then
  case "$only" in
    opencv|metis|exiv2|proj) "build_$only"; exit 0 ;;
    *) die "--only: unknown step '$only' (opencv, metis, exiv2, proj)" ;;
  esac
fi
build_metis
build_exiv2
build_proj
build_opencv
[ "$deps_only" -eq 1 ] && { log "third_party archives ready in $prefix"; exit 0; }

# --- orthofuse, linked -static ---
log "orthofuse: configuring $build_dir"
cmake -S "$here" -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=Release -DORTHOFUSE_STATIC=ON \
  -DORTHOFUSE_STATIC_PREFIX="$prefix" -DORTHOFUSE_BUILD_TESTS=OFF -DORTHOFUSE_BUILD_BENCH=OFF >&2
cmake --build "$build_dir" -j "$jobs" --target orthofuse >&2
bin="$build_dir/tools/orthofuse/orthofuse"
"$bin" --version >/dev/null || die "$bin does not run"
if ldd "$bin" >/dev/null 2>&1; then
  ldd "$bin" >&2
  die "$bin links shared libraries"
fi
stripped="$(mktemp)"
strip -o "$stripped" "$bin"
log "built $bin in $((SECONDS - start_s)) s: $(stat -c %s "$bin") bytes ($(stat -c %s "$stripped") stripped);" \
  "ldd: $(ldd "$bin" 2>&1 | tr -d '\t')"
rm -f "$stripped"
compare_with_dynamic "$bin" || { log "the static binary's outputs differ from the normal build's"; echo "$bin"; exit 1; }
log "README demo outputs identical to the normal build's"
echo "$bin"
