#!/usr/bin/env bash
# Chapter 4 measured properly: Table 4.1 over seeds, then tracking on the learned detections.
#
#   scripts/chapter4_table.sh DETECTOR.pt [OUT] [extra 'video compare' options...]
#
# 1. renders synthetic KITTI tracking sequences (24 x 80 frames at 624x188, the last 16 the val
#    split: 4 val sequences held only 14 Easy and 27 Moderate pedestrians, under the 41 objects
#    a cell needs before the AP|R40 cap stops binding; `video compare` prints every cell's
#    count and flags one that falls short);
# 2. `roadsight video compare`: Base, D, F, FD and ConvLSTM, each trained with the same budget
#    for seeds 0, 1, 2, mean ± std per cell and each gain set against the seed spread;
# 3. `roadsight track compare`: SORT and ours on Base's and every variant's detections
#    (HOTA / MOTA / IDF1 / IDSW, mean ± std over seeds), with the published thresholds;
# 4. the same with per-class score thresholds fitted for each tracker and each detector on
#    that detector's detections of the *training* sequences (`track compare --fit-det-root`;
#    the val sequences stay unseen by the fit; the focal-loss detector scores pedestrians
#    lower than cars, and every temporal variant rescales the scores its own way), then
#    each tracker's memory (SORT max_age, ours lost_buffer) at those thresholds; WORKERS
#    (default 2) grid points at once.
# DETECTOR.pt is a detector trained at the same input size (e.g. the demo's
# runs/demo/detector-train/run/checkpoints/last.pt; the ConvLSTM row needs a one-tap detector:
# with the demo's two-tap one pass --variants D,F,FD). On 2 CPU cores the default budget
# (600 steps per run, 12 runs) takes a few hours; pass --steps to shorten it.
set -euo pipefail
if [ $# -lt 1 ]; then
  echo "usage: $0 DETECTOR.pt [OUT] [extra 'roadsight video compare' options]" >&2
  exit 2
fi
detector=$1
out=${2:-runs/chapter4}
shift $(( $# >= 2 ? 2 : 1 ))
roadsight=${ROADSIGHT:-roadsight}
data="$out/tracking"
if [ ! -f "$data/training/evaluate_tracking.seqmap.val" ]; then
  "$roadsight" data synth tracking --out "$data" --sequences 24 --val-sequences 16 \
    --frames 80 --width 624 --height 188 --seed 0 --workers 2
fi
"$roadsight" video compare --detector "$detector" --data "$data/training" \
  --out "$out/compare" "$@" | tee "$out/table_4_1.txt"
"$roadsight" track compare --det-root "$out/compare/detections" --gt "$data/training" \
  --seqmap "$data/training/evaluate_tracking.seqmap.val" --out "$out/tracks" \
  | tee "$out/tracking.txt"
fit_seqmap="$data/training/evaluate_tracking.seqmap.training_minus_val"
for folder in "$out"/compare/detections/*/; do
  name=$(basename "$folder")
  model="$out/compare/runs/$name/checkpoints/last.pt"
  [ "$name" = base ] && model="$detector"
  [ -f "$out/fit/detections/$name/.done" ] && continue
  "$roadsight" video predict --model "$model" --data "$data/training" \
    --split training_minus_val --out "$out/fit/detections/$name"
  touch "$out/fit/detections/$name/.done"
done
"$roadsight" track compare --det-root "$out/compare/detections" --gt "$data/training" \
  --seqmap "$data/training/evaluate_tracking.seqmap.val" --out "$out/tracks-fitted" \
  --fit-det-root "$out/fit/detections" --fit-seqmap "$fit_seqmap" --workers "${WORKERS:-2}" \
  | tee "$out/tracking-fitted.txt"
echo "tables: $out/table_4_1.txt $out/tracking.txt $out/tracking-fitted.txt"
