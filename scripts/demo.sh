#!/usr/bin/env bash
# The main job end to end: pose database -> benchmark sequences -> tracking in the three
# modes -> evaluation report.  Uses the CMU files of $DATA (POSETRACK_DATA or
# ../shared/datasets) when they are there; otherwise posetrack's own procedural motions,
# and says so.  SUITE=quick for the short version (make demo-quick).  JOBS worker
# processes (default: the number of cores) render, track and evaluate one sequence each.
set -euo pipefail
BIN=${BIN:-.venv/bin}
OUT=${OUT:-results/demo}
DATA=${DATA:-${POSETRACK_DATA:-../shared/datasets}}
SUITE=${SUITE:-standard}
JOBS=${JOBS:-$(getconf _NPROCESSORS_ONLN 2>/dev/null || echo 1)}
START=$(date +%s)
mkdir -p "$OUT"
if [ -d "$DATA/cmu-mocap/train" ]; then
  export POSETRACK_DATA="$DATA"
  SRC="$DATA/cmu-mocap/train"
  echo "demo: motion capture from $DATA/cmu-mocap; suite '$SUITE'"
else
  echo "demo: no CMU data under $DATA; using posetrack's procedural motions and suite instead"
  "$BIN/posetrack" make-motions --out "$OUT/motions" --seconds 8
  SRC="$OUT/motions"
  SUITE=procedural
fi
"$BIN/posetrack" build-db "$SRC" --out "$OUT/db.h5" -q
"$BIN/posetrack" db-info "$OUT/db.h5"
"$BIN/posetrack" synth --suite "$SUITE" --out "$OUT/sequences" --jobs "$JOBS" -q
for mode in hybrid local db; do
  "$BIN/posetrack" track "$OUT/sequences" --db "$OUT/db.h5" --out "$OUT/results" --mode "$mode" \
    --overwrite --jobs "$JOBS" -q
done
# --strict: exit 3 when a sequence of suite.json or of one mode has no result (CI gate)
"$BIN/posetrack" evaluate "$OUT/results" --out "$OUT/report" --strict --jobs "$JOBS" -q
echo "demo: done in $(( $(date +%s) - START )) s with $JOBS jobs; the report is" \
  "$OUT/report/report.md (machine-readable: $OUT/report/report.json)"
