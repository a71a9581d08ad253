#!/usr/bin/env bash
# Issue 13's five rows, each scored out of fold on real KITTI frames with one protocol:
#
#   scripts/kitti_fewshot_table.sh ROOT_A ROOT_B [OUT] [extra key=value overrides...]
#
# `roadsight detect cv` holds each root out once (the detector trained on the other one predicts
# all its frames), pools both roots' out-of-fold result files and scores them in ONE KITTI
# evaluation, with the objects per cell. All rows share one synthetic pretraining (cached in
# $ROADSIGHT_CACHE, trained by the first row that needs it), and every row is a departure from
# the preset kitti-fewshot-cpu, which is the last row:
#   1. synthetic only, zero-shot          the preset's pretraining alone (never saw a real frame)
#   2. real only, from scratch             data.synthetic=null (same steps, augmentation, copy-paste)
#   3. synthetic-pretrained, fine-tuned    data.synthetic.share=0 (real batches only after it)
#   4. mixed batches, no copy-paste        data.augment.copy_paste.prob=0
#   5. kitti-fewshot-cpu                   the preset (row 2 is its --baseline)
# Extra overrides apply to every row, e.g. data.synthetic.car_look=detailed. On 2 idle CPU
# cores: one pretraining (~600 steps) and eight fine-tunings of 300 steps of batch 8.
set -euo pipefail
if [ $# -lt 2 ]; then
  echo "usage: $0 ROOT_A ROOT_B [OUT] [extra key=value overrides]" >&2
  exit 2
fi
a=$1 b=$2
out=${3:-runs/kitti-fewshot}
shift $(( $# >= 3 ? 3 : 2 ))
roadsight=${ROADSIGHT:-roadsight}
cv() { "$roadsight" detect cv --config kitti-fewshot-cpu --data "$a" --data "$b" "$@"; }
cv --out "$out/zero-shot" --zero-shot --no-baseline --name "synthetic only, zero-shot" "$@"
cv --out "$out/preset" --name kitti-fewshot-cpu "$@"  # row 5 and its baseline, row 2
cv --out "$out/fine-tuned" --no-baseline --name "synthetic-pretrained, fine-tuned" \
  data.synthetic.share=0 "$@"
cv --out "$out/mixed" --no-baseline --name "mixed batches, no copy-paste" \
  data.augment.copy_paste.prob=0 "$@"
"$roadsight" detect cv-table "$out/zero-shot" "$out/preset/baseline" "$out/fine-tuned" \
  "$out/mixed" "$out/preset" --out "$out/table.md"
