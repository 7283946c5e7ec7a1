#!/usr/bin/env bash
# COLMAP 3.8 (CPU) on the frames of a simulated flight, side by side with
# orthofuse (issue 10). Stages: feature_extractor (one OPENCV camera with the
# flight's calibration), then for each matcher (sequential_matcher, and
# spatial_matcher with the fused GNSS/IMU camera positions written into the
# database as position priors): matcher, mapper, model_aligner to the same
# positions (ENU of the flight origin, so the aligned model is in the truth's
# frame), model_converter to text, and the ATE against the simulator's truth
# (paper_bench --colmap-ate).
#
# Every stage runs under `/usr/bin/time -v` and `timeout` (wall, user + sys
# CPU, peak resident memory). A stage that fails or times out is reported and
# the matcher's remaining stages are skipped. If the mapper splits the flight
# into several models or leaves frames out, the summary says so; the ATE is
# that of the largest model.
#
#   tools/bench/colmap/run_colmap.sh DATA_DIR WORK_DIR
#     DATA_DIR: `orthofuse simulate` output (DATA_DIR/flight, DATA_DIR/truth)
#     WORK_DIR: created; database, models, logs and WORK_DIR/summary.md
#   environment (defaults):
#     PAPER_BENCH=build/tools/bench/paper_bench   COLMAP=colmap
#     COLMAP_THREADS=2          threads of every stage
#     COLMAP_STAGE_TIMEOUT_S=900   per stage
#     COLMAP_MATCHERS="sequential spatial"
#     COLMAP_SEQUENTIAL_OVERLAP=10      (COLMAP's default)
#     COLMAP_SPATIAL_NEIGHBORS=10       (COLMAP's default is 50: 5x the pairs)
#     COLMAP_MAX_FEATURES=2000          (COLMAP's default is 8192; see below)
#     COLMAP_MAX_IMAGE_SIZE=1920        (the full frame; COLMAP's default 3200 is larger than it)
#     NICE=0                    niceness of every stage
# Why 2000 features: orthofuse extracts at most 2000 per frame, and with
# COLMAP's 8192 the sequential matcher alone does ~16x the descriptor work of
# a 2000-feature run (105 s wall on the quiet 2-core machine), i.e. ~28 min,
# which does not fit the issue's one-hour budget for the whole benchmark. Pass
# COLMAP_MAX_FEATURES=8192 to run COLMAP's default (and raise the timeout).
set -u -o pipefail

if [[ $# -ne 2 ]]; then
  echo "usage: $0 DATA_DIR WORK_DIR" >&2
  exit 2
fi
DATA=$(realpath "$1")
WORK=$2
PAPER_BENCH=${PAPER_BENCH:-build/tools/bench/paper_bench}
COLMAP=${COLMAP:-colmap}
THREADS=${COLMAP_THREADS:-2}
TIMEOUT_S=${COLMAP_STAGE_TIMEOUT_S:-900}
MATCHERS=${COLMAP_MATCHERS:-sequential spatial}
OVERLAP=${COLMAP_SEQUENTIAL_OVERLAP:-10}
NEIGHBORS=${COLMAP_SPATIAL_NEIGHBORS:-10}
MAX_FEATURES=${COLMAP_MAX_FEATURES:-2000}
MAX_IMAGE_SIZE=${COLMAP_MAX_IMAGE_SIZE:-1920}
NICE=${NICE:-0}
IMAGES=$DATA/flight/cam0/data

for tool in "$COLMAP" /usr/bin/time timeout /usr/bin/python3; do
  if ! command -v "$tool" >/dev/null; then
    echo "run_colmap.sh: '$tool' not found (COLMAP: apt-get install colmap)" >&2
    exit 1
  fi
done
if [[ ! -x $PAPER_BENCH ]]; then
  echo "run_colmap.sh: $PAPER_BENCH not built (cmake --build build --target paper_bench)" >&2
  exit 1
fi
if [[ ! -d $IMAGES || ! -d $DATA/truth ]]; then
  echo "run_colmap.sh: $DATA has no flight/cam0/data or truth/ (orthofuse simulate --out DIR)" >&2
  exit 1
fi
mkdir -p "$WORK"
WORK=$(realpath "$WORK")
SUMMARY=$WORK/summary.md
NUM_FRAMES=$(ls "$IMAGES" | wc -l)

"$PAPER_BENCH" --data "$DATA" --colmap-priors "$WORK" || exit 1
CAMERA_PARAMS=$(cat "$WORK/camera.txt")

SECONDS_START=$(date +%s)
STAGE_ROWS=()
ATE_ROWS=()
NOTES=()
TOTAL_WALL=()

# The summary so far (rewritten after every stage: a run stopped early keeps
# what finished).
write_summary() {
  {
    echo "COLMAP $($COLMAP -h 2>&1 | sed -n 's/^COLMAP \([0-9.]*\).*/\1/p' | head -1) (CPU, $THREADS threads," \
      "niced $NICE) on $NUM_FRAMES frames of $DATA; SIFT max $MAX_FEATURES features on frames downscaled to at most $MAX_IMAGE_SIZE px, sequential overlap $OVERLAP," \
      "spatial $NEIGHBORS neighbours; each stage under timeout $TIMEOUT_S s; load average when written" \
      "$(cut -d' ' -f1-3 /proc/loadavg); script running for $(( $(date +%s) - SECONDS_START )) s"
    echo
    echo "| COLMAP stage | wall s | CPU s (user + sys) | peak memory MB | status |"
    echo "|---|---|---|---|---|"
    printf '%s\n' "${STAGE_ROWS[@]}"
    echo
    echo "| run | registered | ATE translation RMSE cm | max cm | ATE rotation RMSE deg |"
    echo "|---|---|---|---|---|"
    ((${#ATE_ROWS[@]})) && printf '%s\n' "${ATE_ROWS[@]}"
    echo
    for n in "${NOTES[@]}"; do echo "- $n"; done
  } >"$SUMMARY.tmp" && mv "$SUMMARY.tmp" "$SUMMARY"
}

# run_stage NAME LOG cmd...: runs the command niced under timeout and
# /usr/bin/time -v; appends a row "| NAME | wall | cpu | peak MB | status |".
run_stage() {
  local name=$1 log=$2
  shift 2
  local status=ok rc
  /usr/bin/time -v -o "$log.time" timeout "$TIMEOUT_S" nice -n "$NICE" "$@" >"$log" 2>&1
  rc=$?
  if [[ $rc -eq 124 ]]; then
    status="timed out after ${TIMEOUT_S} s"
  elif [[ $rc -ne 0 ]]; then
    status="failed (exit $rc, see $log)"
  fi
  local wall cpu mem
  read -r wall cpu mem < <(/usr/bin/python3 - "$log.time" <<'EOF'
import sys
wall = cpu = mem = float("nan")
try:
    for line in open(sys.argv[1]):
        k, _, v = line.strip().rpartition(": ")
        if k == "User time (seconds)": cpu = float(v) if cpu != cpu else cpu + float(v)
        elif k == "System time (seconds)": cpu = float(v) if cpu != cpu else cpu + float(v)
        elif k.startswith("Elapsed (wall clock) time"):
            parts = [float(p) for p in v.split(":")]
            wall = sum(p * 60 ** i for i, p in enumerate(reversed(parts)))
        elif k == "Maximum resident set size (kbytes)": mem = float(v) / 1024
except OSError:
    pass
print(f"{wall:.1f} {cpu:.1f} {mem:.0f}")
EOF
)
  STAGE_ROWS+=("| $name | $wall | $cpu | $mem | $status |")
  echo "[run_colmap] $name: wall $wall s, CPU $cpu s, peak $mem MB, $status"
  write_summary
  [[ $status == ok ]]
}

# Largest model (most registered images) under a sparse folder: "DIR COUNT MODELS".
largest_model() {
  local best="" best_n=0 models=0 d n
  for d in "$1"/*/; do
    [[ -f $d/images.bin ]] || continue
    models=$((models + 1))
    n=$("$COLMAP" model_analyzer --path "$d" 2>&1 | sed -n 's/.*Registered images: *\([0-9]*\).*/\1/p' | head -1)
    n=${n:-0}
    if ((n > best_n)); then best=$d; best_n=$n; fi
  done
  echo "$best $best_n $models"
}

echo "[run_colmap] $NUM_FRAMES frames of $DATA, $THREADS threads, load average $(cut -d' ' -f1-3 /proc/loadavg)"
rm -f "$WORK/database.db"
EXTRACT_OK=1
run_stage "feature_extractor" "$WORK/feature_extractor.log" "$COLMAP" feature_extractor \
  --database_path "$WORK/database.db" --image_path "$IMAGES" \
  --ImageReader.single_camera 1 --ImageReader.camera_model OPENCV --ImageReader.camera_params "$CAMERA_PARAMS" \
  --SiftExtraction.use_gpu 0 --SiftExtraction.num_threads "$THREADS" \
  --SiftExtraction.max_num_features "$MAX_FEATURES" --SiftExtraction.max_image_size "$MAX_IMAGE_SIZE" || EXTRACT_OK=0

for matcher in $MATCHERS; do
  [[ $EXTRACT_OK -eq 1 ]] || break
  dir=$WORK/$matcher
  rm -rf "$dir"
  mkdir -p "$dir/sparse"
  db=$dir/database.db
  cp "$WORK/database.db" "$db"
  case $matcher in
    sequential)
      match_cmd=("$COLMAP" sequential_matcher --database_path "$db" --SiftMatching.use_gpu 0
                 --SiftMatching.num_threads "$THREADS" --SequentialMatching.overlap "$OVERLAP")
      ;;
    spatial)
      # Position priors (ENU m) into the images table: spatial_matcher reads prior_tx/ty/tz.
      /usr/bin/python3 - "$db" "$WORK/positions_enu.txt" <<'EOF' || { NOTES+=("spatial: could not write the priors"); continue; }
import sqlite3, sys
db = sqlite3.connect(sys.argv[1])
n = 0
for line in open(sys.argv[2]):
    name, x, y, z = line.split()
    n += db.execute("UPDATE images SET prior_tx=?, prior_ty=?, prior_tz=? WHERE name=?",
                    (float(x), float(y), float(z), name)).rowcount
db.commit()
print(f"position priors written for {n} images")
EOF
      match_cmd=("$COLMAP" spatial_matcher --database_path "$db" --SiftMatching.use_gpu 0
                 --SiftMatching.num_threads "$THREADS" --SpatialMatching.is_gps 0 --SpatialMatching.ignore_z 1
                 --SpatialMatching.max_num_neighbors "$NEIGHBORS")
      ;;
    *)
      echo "run_colmap.sh: unknown matcher $matcher" >&2
      continue
      ;;
  esac
  run_stage "${matcher}_matcher" "$dir/matcher.log" "${match_cmd[@]}" || continue
  run_stage "mapper ($matcher)" "$dir/mapper.log" "$COLMAP" mapper --database_path "$db" --image_path "$IMAGES" \
    --output_path "$dir/sparse" --Mapper.num_threads "$THREADS" || continue
  read -r model registered models < <(largest_model "$dir/sparse")
  if [[ -z $model ]]; then
    NOTES+=("$matcher: COLMAP's mapper produced no model")
    continue
  fi
  if ((models > 1)); then
    NOTES+=("$matcher: the mapper split the flight into $models models; the largest has $registered/$NUM_FRAMES frames")
  elif ((registered < NUM_FRAMES)); then
    NOTES+=("$matcher: COLMAP registered $registered/$NUM_FRAMES frames")
  else
    NOTES+=("$matcher: one model, all $registered/$NUM_FRAMES frames registered")
  fi
  mkdir -p "$dir/aligned" "$dir/aligned_txt"
  run_stage "model_aligner ($matcher)" "$dir/model_aligner.log" "$COLMAP" model_aligner --input_path "$model" \
    --output_path "$dir/aligned" --ref_images_path "$WORK/positions_enu.txt" --ref_is_gps 0 \
    --alignment_type custom --robust_alignment 1 --robust_alignment_max_error 1.0 || continue
  "$COLMAP" model_converter --input_path "$dir/aligned" --output_path "$dir/aligned_txt" --output_type TXT \
    >"$dir/model_converter.log" 2>&1 || { NOTES+=("$matcher: model_converter failed"); continue; }
  row=$("$PAPER_BENCH" --data "$DATA" --colmap-ate "$dir/aligned_txt" --label "COLMAP $matcher") && ATE_ROWS+=("$row")
  write_summary
done

write_summary
cat "$SUMMARY"
