#!/bin/sh
# The ortho stage of two builds on the same input, interleaved (A B A B ...)
# so that both see the same machine load: `orthofuse ortho` of a flight with
# a given trajectory and DTM (by default the 84-frame road flight and its
# batch run's outputs), wall and CPU of the stage and of its tiles part
# (frame decodes + rendering + overlapped compression), medians and ratios,
# then the two orthos' pixels compared (ortho_bench --compare-only), their
# geolocation against the simulator's truth (orthofuse evaluate, when
# FLIGHT/../truth exists), and with PERF=1 the rendering's CPU: one perf
# record per side, the share of the samples in RenderOrtho's per-cell code
# (RenderOrtho's lambdas, Resampler, TerrainSampler, TileWorldMap) times the
# process CPU of that run.
#   [PERF=1] tools/bench/ortho_ab.sh BASE_BUILD NEW_BUILD [RUNS] [FLIGHT TRAJECTORY DTM]
# e.g. PERF=1 nice -n -10 tools/bench/ortho_ab.sh /work/main/build build 5
set -eu
base=$1
new=$2
runs=${3:-5}
flight=${4:-/tmp/ofm_road84/flight}
traj=${5:-/tmp/ofm_road84/out_main/trajectory.txt}
dtm=${6:-/tmp/ofm_road84/out_main/dtm.tif}
out=$(mktemp -d /tmp/ortho_ab.XXXXXX)
trap 'rm -rf "$out"' EXIT
echo "ortho A/B: base $base, new $new, $runs runs each, flight $flight; load: $(uptime | sed 's/.*load/load/')"
i=1
while [ "$i" -le "$runs" ]; do
  for side in base new; do
    if [ "$side" = base ]; then b=$base; else b=$new; fi
    line=$("$b/tools/orthofuse/orthofuse" ortho "$flight" "$out/$side" --trajectory "$traj" --dtm "$dtm" 2>&1 |
      grep 'wall (cpu) s:')
    # "wall (cpu) s: geometry G (g), illumination I (i), tiles T (t), write W (w), total X (x)"
    echo "$line" | sed 's/[(),]/ /g' | awk -v s="$side" -v r="$i" \
      '{print s, r, $11, $12, $17, $18}' >>"$out/times"
    echo "run $i $side: $line"
  done
  i=$((i + 1))
done
# Medians per side: tiles wall, tiles cpu, total wall, total cpu.
awk '
function median(arr, n,   i, j, t) {
  for (i = 2; i <= n; i++) for (j = i; j > 1 && arr[j - 1] > arr[j]; j--) { t = arr[j]; arr[j] = arr[j - 1]; arr[j - 1] = t }
  return n % 2 ? arr[(n + 1) / 2] : (arr[n / 2] + arr[n / 2 + 1]) / 2
}
{ n[$1]++; k = n[$1]; tw[$1, k] = $3; tc[$1, k] = $4; xw[$1, k] = $5; xc[$1, k] = $6 }
END {
  split("base new", sides, " ")
  for (q = 1; q <= 2; q++) {
    s = sides[q]; m = n[s]
    for (k = 1; k <= m; k++) { a[k] = tw[s, k] } ; TW[s] = median(a, m)
    for (k = 1; k <= m; k++) { a[k] = tc[s, k] } ; TC[s] = median(a, m)
    for (k = 1; k <= m; k++) { a[k] = xw[s, k] } ; XW[s] = median(a, m)
    for (k = 1; k <= m; k++) { a[k] = xc[s, k] } ; XC[s] = median(a, m)
    printf "%s median: ortho stage wall %.3f s, cpu %.3f s; tiles wall %.3f s, cpu %.3f s\n", s, XW[s], XC[s], TW[s], TC[s]
  }
  printf "ratio base / new: ortho stage wall %.2fx, cpu %.2fx; tiles wall %.2fx, cpu %.2fx\n",
    XW["base"] / XW["new"], XC["base"] / XC["new"], TW["base"] / TW["new"], TC["base"] / TC["new"]
}' "$out/times"
"$new/tools/bench/ortho_bench" --compare-only "$out/new/ortho.tif" "$out/base/ortho.tif"
truth=$(dirname "$flight")/truth
if [ -d "$truth" ]; then
  for side in base new; do
    echo "$side: $("$new/tools/orthofuse/orthofuse" evaluate --truth "$truth" --flight "$flight" "$out/$side" 2>&1 |
      grep 'geolocation:' | sed 's/^ *//')"
  done
fi
if [ "${PERF:-0}" = 1 ] && command -v perf >/dev/null; then
  for side in base new; do
    if [ "$side" = base ]; then b=$base; else b=$new; fi
    perf record -q -o "$out/$side.perf" "$b/tools/orthofuse/orthofuse" ortho "$flight" "$out/p$side" \
      --trajectory "$traj" --dtm "$dtm" >"$out/$side.plog" 2>&1
    cpu=$(grep 'wall (cpu) s:' "$out/$side.plog" | sed 's/[(),]/ /g' | awk '{print $18}')
    perf report -i "$out/$side.perf" --no-children --sort dso,sym 2>/dev/null | grep -E '^ +[0-9]' |
      awk -v s="$side" -v cpu="$cpu" '/orthofuse +\[\.\] .*(RenderOrtho|Resampler|TerrainSampler|TileWorldMap)/ &&
        !/ParallelFor/ {r += $1} /clear_page/ {c += $1}
        END {printf "%s perf: rendering %.1f %% of %.3f cpu-s = %.3f cpu-s; clear_page %.1f %%\n", s, r, cpu, r * cpu / 100, c}'
  done
fi
echo "load after: $(uptime | sed 's/.*load/load/')"
