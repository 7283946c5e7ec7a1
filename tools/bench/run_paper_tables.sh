#!/usr/bin/env bash
# Regenerates docs/benchmarks.md: the paper's Tables 2-4 (paper_bench) on the
# simulated road (84 frames) and hill (222 frames) flights, the feature /
# matcher table (match_bench), COLMAP 3.8 side by side on the road flight
# (tools/bench/colmap/run_colmap.sh) with the orthofuse / COLMAP ratios, and
# time per frame + peak memory against flight length (paper_bench on
# generated long flights at reduced size, one process per length).
# Every figure in the output is printed by one of these programs; this script
# only pastes their tables, the machine description and the commands.
#
#   tools/bench/run_paper_tables.sh [OUT.md]        (default docs/benchmarks.md)
#   environment (defaults):
#     BUILD=build           build folder with orthofuse, paper_bench, match_bench
#     DATA_ROOT=/tmp        where the simulated flights are (simulated once when missing)
#     SCALING_FRAMES="250 500 1000"   SCALING_SIZE="320 180"
#     COLMAP_WORK=$DATA_ROOT/ofm_colmap_road84   RUN_COLMAP=1 (0: reuse COLMAP_WORK/summary.md
#                           from an earlier run_colmap.sh, said so in the output)
#     REUSE_LOGS=0          1: do not rerun the benchmarks, rebuild the page from the logs of the last
#                           run in $DATA_ROOT/ofm_paper_tables_logs (e.g. once COLMAP has finished)
#     HILL=1                include the hill flight, simulated if missing (0: skip; auto: only if
#                           already simulated)
#     NICE=0                niceness of the simulations and of COLMAP
#     BENCH_NICE=0          niceness of the orthofuse benchmarks
#   On a shared machine run the whole script at a higher priority than the other
#   load (e.g. `nice -n -10 tools/bench/run_paper_tables.sh`, with
#   kernel.sched_autogroup_enabled=0 so that nice acts between sessions): COLMAP
#   and orthofuse then see the same machine, which is what the ratios need.
#     COLMAP_MAX_FEATURES, COLMAP_MAX_IMAGE_SIZE, ...: passed to run_colmap.sh (see there)
# Run from the repository root. Takes ~1 h on a loaded 2-core machine, most
# of it COLMAP.
set -u -o pipefail

OUT=${1:-docs/benchmarks.md}
BUILD=${BUILD:-build}
DATA_ROOT=${DATA_ROOT:-/tmp}
SCALING_FRAMES=${SCALING_FRAMES:-250 500 1000}
read -r SCALE_W SCALE_H <<<"${SCALING_SIZE:-320 180}"
COLMAP_WORK=${COLMAP_WORK:-$DATA_ROOT/ofm_colmap_road84}
RUN_COLMAP=${RUN_COLMAP:-1}
REUSE_LOGS=${REUSE_LOGS:-0}
HILL=${HILL:-1}
NICE=${NICE:-0}
BENCH_NICE=${BENCH_NICE:-0}
# Small frames: the default extractor (FAST 10, 31 px patch, 80 px grid cells,
# 2000 features) finds ~330 corners in a 320x180 frame and the mapper loses
# the flight (26/1000 frames registered); these settings keep ~800 per frame.
SCALING_EXTRACTOR=${SCALING_EXTRACTOR:---fast 5 --orb-patch 15 --grid 20 --max-features 800}
ORTHOFUSE=$BUILD/tools/orthofuse/orthofuse
PAPER_BENCH=$BUILD/tools/bench/paper_bench
MATCH_BENCH=$BUILD/tools/bench/match_bench
T_SCRIPT=$(date +%s)
# The niceness the script itself was started at (the NICE / BENCH_NICE values
# below are increments on top of it) and whether nice acts across sessions.
BASE_NICE=$(nice)
AUTOGROUP=$(cat /proc/sys/kernel/sched_autogroup_enabled 2>/dev/null || echo unknown)
ROAD=$DATA_ROOT/ofm_road84
HILLDIR=$DATA_ROOT/ofm_hill222
LOG_DIR=$DATA_ROOT/ofm_paper_tables_logs
mkdir -p "$LOG_DIR"

for b in "$ORTHOFUSE" "$PAPER_BENCH" "$MATCH_BENCH"; do
  if [[ ! -x $b ]]; then
    echo "run_paper_tables.sh: $b is not built (cmake --build $BUILD --target orthofuse paper_bench match_bench)" >&2
    exit 1
  fi
done

# complete DIR: every frame of a simulated flight is on disk.
complete() {
  local n
  n=$(sed -n 's/^num_frames: //p' "$1/truth/scene.yaml" 2>/dev/null)
  [[ -n $n && $(ls "$1/flight/cam0/data" 2>/dev/null | wc -l) -eq $n ]]
}
# simulate DIR ARGS...: once (kept for later runs); fails if DIR holds an
# incomplete simulation (another process may still be writing it).
simulate() {
  local dir=$1
  shift
  complete "$dir" && return 0
  if [[ -e $dir/truth/scene.yaml ]]; then
    echo "run_paper_tables.sh: $dir holds an incomplete simulation (still being written?)" >&2
    return 1
  fi
  echo "[paper_tables] simulating $dir: $*"
  nice -n "$NICE" "$ORTHOFUSE" simulate --out "$dir" "$@" >"$LOG_DIR/$(basename "$dir")_simulate.log" 2>&1 || {
    echo "run_paper_tables.sh: simulation of $dir failed (see $LOG_DIR)" >&2
    return 1
  }
}
simulate "$ROAD" --scene road --frames 84 || exit 1
HILL_NOTE=""
if [[ $HILL == auto ]]; then
  if complete "$HILLDIR"; then HILL=1; else
    HILL=0
    HILL_NOTE="The hill flight ($HILLDIR, 222 frames) was not complete on disk when this ran: no hill tables."
  fi
elif [[ $HILL -eq 1 ]]; then
  simulate "$HILLDIR" --scene hill --frames 222 || exit 1
fi
for n in $SCALING_FRAMES; do
  simulate "$DATA_ROOT/ofm_scale_${n}_${SCALE_W}x${SCALE_H}" --scene road --frames "$n" --width "$SCALE_W" \
    --height "$SCALE_H" || exit 1
done

T0=$(date +%s)
SIM_S=$((T0 - T_SCRIPT))
if [[ $REUSE_LOGS -eq 1 && -f $LOG_DIR/started ]]; then
  STARTED="$(cat "$LOG_DIR/started"); rerun with REUSE_LOGS=1 at $(date -u '+%H:%M UTC'): logs already in $LOG_DIR reused, missing ones run then; each program prints its own load average"
else
  REUSE_LOGS=0
  date -u '+%Y-%m-%d %H:%M UTC' >"$LOG_DIR/started"
  STARTED=$(cat "$LOG_DIR/started")
fi

# run LOG cmd...: niced, output kept in LOG (exit code in LOG.rc) and echoed;
# with REUSE_LOGS=1 the log of the earlier run is used instead.
run() {
  local log=$1
  shift
  if [[ $REUSE_LOGS -eq 1 && -f $log.rc ]]; then
    cat "$log"
    return "$(cat "$log.rc")"
  fi
  echo "[paper_tables] $*"
  nice -n "$BENCH_NICE" "$@" >"$log" 2>&1
  local rc=$?
  echo "$rc" >"$log.rc"
  cat "$log"
  return $rc
}

# Markdown table lines of a log (lines starting with '|').
tables() { grep '^|' "$1"; }
# The caption lines "Table N ..." with the table after them.
section() {  # section LOG "Table 2"
  awk -v key="$2" 'index($0, key) == 1 {p = 1; seen = 0} p && seen && !/^\|/ {p = 0} p {print} p && /^\|/ {seen = 1}' "$1"
}

run "$LOG_DIR/paper_road.log" "$PAPER_BENCH" --data "$ROAD" --name road84 --out "$DATA_ROOT/ofm_paper_road84"
ROAD_RC=$?
HILL_RC=0
if [[ $HILL -eq 1 ]]; then
  run "$LOG_DIR/paper_hill.log" "$PAPER_BENCH" --data "$HILLDIR" --name hill222 --out "$DATA_ROOT/ofm_paper_hill222"
  HILL_RC=$?
fi
run "$LOG_DIR/match_road.log" "$MATCH_BENCH" --cache "$ROAD" --features orb --repeat 3
run "$LOG_DIR/match_road_sift.log" "$MATCH_BENCH" --cache "$ROAD" --features sift --matchers bf,flann --repeat 1
SCALING_ROWS=()
for n in $SCALING_FRAMES; do
  dir=$DATA_ROOT/ofm_scale_${n}_${SCALE_W}x${SCALE_H}
  run "$LOG_DIR/scaling_$n.log" "$PAPER_BENCH" --data "$dir" --name "scale$n" --variants bf:0 --ortho bf:0 $SCALING_EXTRACTOR \
    --out "$DATA_ROOT/ofm_paper_scale$n"
  SCALING_ROWS+=("$(sed -n 's/^scaling row: //p' "$LOG_DIR/scaling_$n.log")")
done

COLMAP_ENV=$(env | grep -E '^COLMAP_' | sort | tr '\n' ' ')
COLMAP_NOTE="run by this script (environment: ${COLMAP_ENV:-defaults})"
if [[ $RUN_COLMAP -eq 1 ]]; then
  PAPER_BENCH=$PAPER_BENCH NICE=$NICE tools/bench/colmap/run_colmap.sh "$ROAD" "$COLMAP_WORK" \
    >"$LOG_DIR/colmap_road.log" 2>&1
  cat "$LOG_DIR/colmap_road.log"
else
  COLMAP_NOTE="reused from an earlier \`tools/bench/colmap/run_colmap.sh $ROAD $COLMAP_WORK\` (summary.md of $(date -u -r "$COLMAP_WORK/summary.md" '+%Y-%m-%d %H:%M UTC' 2>/dev/null || echo 'missing'))"
fi

# Ratios orthofuse / COLMAP from the printed tables: orthofuse's Table 2 total
# (guided BF, homogenisation 4) vs the sum of COLMAP's extraction, matching
# and mapper wall (and CPU) times for each COLMAP matcher.
RATIOS=$(/usr/bin/python3 - "$LOG_DIR/paper_road.log" "$COLMAP_WORK/summary.md" <<'EOF'
import re, sys
def cells(line): return [c.strip() for c in line.strip().strip('|').split('|')]
of = None
ate = None
for line in open(sys.argv[1]):
    c = cells(line) if line.startswith('|') else []
    if c and c[0] == 'bf, homog. 4' and len(c) == 9 and of is None:
        m = re.match(r'([\d.]+) \(([\d.]+)\)', c[4]); of = (float(m.group(1)), float(m.group(2)))
    elif c and c[0] == 'bf, homog. 4' and len(c) == 6:
        ate = (float(c[2]), float(c[4]))
try:
    summary = open(sys.argv[2]).read().splitlines()
except OSError:
    print("COLMAP summary missing: no ratio"); sys.exit(0)
stages, ates = {}, {}
for line in summary:
    if not line.startswith('|') or line.startswith('|---'): continue
    c = cells(line)
    try:
        if len(c) == 5 and c[4] == 'ok':
            stages[c[0]] = (float(c[1]), float(c[2]))
        if c[0].startswith('COLMAP ') and '/' in c[1]:
            ates[c[0][7:]] = (float(c[2]), float(c[4]), c[1])
    except ValueError:  # a header row
        pass
if of is None or 'feature_extractor' not in stages:
    print("orthofuse or COLMAP figures missing: no ratio"); sys.exit(0)
print("| COLMAP matcher | COLMAP extraction + matching + mapper s (CPU s) | orthofuse bf, homog. 4 s (CPU s) | "
      "speed-up wall | speed-up CPU | COLMAP ATE cm / deg (registered) | orthofuse ATE cm / deg |")
print("|---|---|---|---|---|---|---|")
for m in ('sequential', 'spatial'):
    keys = ['feature_extractor', m + '_matcher', 'mapper (%s)' % m]
    if not all(k in stages for k in keys): continue
    w = sum(stages[k][0] for k in keys); c = sum(stages[k][1] for k in keys)
    a = ates.get(m)
    atxt = '%.2f / %.4f (%s)' % a if a else 'no aligned model'
    otxt = '%.2f / %.4f' % ate if ate else '-'
    print('| %s | %.1f (%.1f) | %.2f (%.2f) | %.1fx | %.1fx | %s | %s |' % (m, w, c, of[0], of[1], w / of[0], c / of[1], atxt, otxt))
EOF
)

{
  echo "# Benchmarks: the paper's tables, COLMAP side by side, scaling"
  echo
  TOTAL_S=$(( $(date +%s) - T_SCRIPT ))
  echo "Generated by \`tools/bench/run_paper_tables.sh\` (started $STARTED; whole script $TOTAL_S s: $SIM_S s"
  echo "simulating the flights that were not on disk, $(( $(date +%s) - T0 )) s of benchmarks and COLMAP;"
  echo "the script ran at niceness $BASE_NICE with kernel.sched_autogroup_enabled=$AUTOGROUP; simulations and COLMAP"
  echo "at \`nice -n $NICE\` and the orthofuse benchmarks at \`nice -n $BENCH_NICE\` on top of that)."
  echo "Do not edit by hand: rerun the script. Flights are"
  echo "simulated by \`orthofuse simulate\` (seed 1, RTK GNSS, radar): road = \`--scene road --frames 84\`,"
  echo "hill = \`--scene hill --frames 222\`, both 1920x1080; scaling = \`--scene road --frames N --width $SCALE_W"
  echo "--height $SCALE_H\`. Times are wall seconds with the process CPU seconds (all threads) in brackets:"
  echo "the machine is shared, so wall time depends on the other load; CPU time much less."
  echo
  echo "## Machine"
  echo
  echo '```'
  lscpu | grep -E '^(Model name|CPU\(s\)|Thread|Core|Socket|CPU max MHz|L2|L3)' || true
  free -m | head -2
  uname -srm
  echo "load average at the end: $(cut -d' ' -f1-3 /proc/loadavg)"
  echo '```'
  echo
  echo "## Road flight (84 frames): Tables 2, 3, 4"
  echo
  echo "\`$PAPER_BENCH --data $ROAD --name road84\` (exit $ROAD_RC):"
  echo
  echo '```'
  grep -E '^(paper_bench|shared|load average)' "$LOG_DIR/paper_road.log"
  echo '```'
  echo
  section "$LOG_DIR/paper_road.log" "Table 2"
  echo
  section "$LOG_DIR/paper_road.log" "Table 3"
  echo
  section "$LOG_DIR/paper_road.log" "Table 4"
  echo
  [[ -n $HILL_NOTE ]] && { echo "$HILL_NOTE"; echo; }
  if [[ $HILL -eq 1 ]]; then
    echo "## Hill flight (222 frames): Tables 2, 3, 4"
    echo
    echo "\`$PAPER_BENCH --data $HILLDIR --name hill222\` (exit $HILL_RC):"
    echo
    echo '```'
    grep -E '^(paper_bench|shared|load average)' "$LOG_DIR/paper_hill.log"
    echo '```'
    echo
    section "$LOG_DIR/paper_hill.log" "Table 2"
    echo
    section "$LOG_DIR/paper_hill.log" "Table 3"
    echo
    section "$LOG_DIR/paper_hill.log" "Table 4"
    echo
  fi
  echo "## Features and matchers (road, 84 frames)"
  echo
  echo "\`$MATCH_BENCH --cache $ROAD --features orb --repeat 3\`: matching time is the best of 3 runs; speed-up = unguided"
  echo "matching time of the same backend / this row's; 'true' = fraction of verified matches within 2 px of"
  echo "the truth reprojection."
  echo
  echo '```'
  grep -E '^(match_bench|orb:|sift:|pairs:)' "$LOG_DIR/match_road.log"
  echo '```'
  echo
  tables "$LOG_DIR/match_road.log"
  echo
  echo "SIFT, guided matchers only (the unguided SIFT baselines cost minutes of CPU):"
  echo "\`$MATCH_BENCH --cache $ROAD --features sift --matchers bf,flann --repeat 1\`"
  echo
  echo '```'
  grep -E '^(sift:)' "$LOG_DIR/match_road_sift.log"
  echo '```'
  echo
  tables "$LOG_DIR/match_road_sift.log"
  echo
  echo "## COLMAP 3.8 side by side (road, 84 frames)"
  echo
  echo "COLMAP figures $COLMAP_NOTE (\`tools/bench/colmap/run_colmap.sh\`: stage times from \`/usr/bin/time -v\`,"
  echo "ATE after \`model_aligner\` to the fused GNSS/IMU camera positions, in the truth's ENU frame):"
  echo
  if [[ -f $COLMAP_WORK/summary.md ]]; then cat "$COLMAP_WORK/summary.md"; else echo "(no $COLMAP_WORK/summary.md: COLMAP has not finished a stage)"; fi
  echo
  echo "orthofuse / COLMAP, computed by the script from the two tables above:"
  echo
  echo "$RATIOS"
  echo
  echo "## Scaling with flight length ($SCALE_W x $SCALE_H frames)"
  echo
  echo "One \`$PAPER_BENCH --data DIR --variants bf:0 --ortho bf:0 $SCALING_EXTRACTOR\` process per length"
  echo "(peak memory = that process's maximum resident set). Per-frame times in ms, wall; total CPU ms per"
  echo "frame beside it. Guided BF without homogenisation, and an extractor set for the small frames (FAST"
  echo "threshold 5, 15 px patch, 20 px grid cells, 800 features): with the 1080p defaults a 320x180 frame"
  echo "keeps ~330 corners and the mapper loses the flight. Registration and ATE at this reduced size say"
  echo "how far the small frames carry, not the accuracy at full size (Tables 3)."
  echo
  echo "| frames | size | variant | inputs ms/frame | extraction | matching | mapper | orthophoto | total ms/frame | total CPU ms/frame | peak memory MB | registered | ATE cm |"
  echo "|---|---|---|---|---|---|---|---|---|---|---|---|---|"
  printf '%s\n' "${SCALING_ROWS[@]}"
} >"$OUT.tmp" && mv "$OUT.tmp" "$OUT"
echo "[paper_tables] wrote $OUT"
