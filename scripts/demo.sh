#!/usr/bin/env bash
# The main job end to end: a pose database from motion capture, its summary, and the
# body model.  Uses the CMU files of $DATA (POSETRACK_DATA or ../shared/datasets) when
# they are there; otherwise posetrack's own procedural motions, and says so.
set -euo pipefail
BIN=${BIN:-.venv/bin}
OUT=${OUT:-results/demo}
DATA=${DATA:-${POSETRACK_DATA:-../shared/datasets}}
mkdir -p "$OUT"
if [ -d "$DATA/cmu-mocap/train" ]; then
  SRC="$DATA/cmu-mocap/train"
  echo "demo: motion capture from $SRC"
else
  echo "demo: no CMU data under $DATA; using posetrack's procedural motions instead"
  "$BIN/posetrack" make-motions --out "$OUT/motions"
  SRC="$OUT/motions"
fi
"$BIN/posetrack" build-db "$SRC" --out "$OUT/db.h5"
"$BIN/posetrack" db-info "$OUT/db.h5"
"$BIN/posetrack" model --out "$OUT/model.obj" --png "$OUT/model.png"
echo "demo: done; outputs in $OUT"
