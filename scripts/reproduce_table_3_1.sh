#!/usr/bin/env bash
# Train and evaluate every preset of the source document's Tables 3.1 and 3.2 on real KITTI.
#
#   scripts/reproduce_table_3_1.sh /data/kitti_object [extra detect-train options...]
#
# KITTI_ROOT holds training/{image_2,label_2,calib}. Without ImageSets/{train,val}.txt a
# random 70/30 split (the document's) is written first. Runs go to runs/detect/<preset>/,
# each evaluation to runs/detect/<preset>/val/ (KITTI result files, error gallery) and its
# table to runs/detect/<preset>/val.txt. Meant for a machine with a GPU and ImageNet
# weights in the torch cache (the presets start from ImageNet, as the document does).
set -euo pipefail
if [ $# -lt 1 ]; then
  echo "usage: $0 KITTI_ROOT [extra 'roadsight detect train' options]" >&2
  exit 2
fi
root=$1
shift
roadsight=${ROADSIGHT:-roadsight}
presets="vgg16 resnet50 resnet101 squeezenet-v1 squeezenet-v2 mobilenet
         vgg16-2tap vgg16-3tap squeezenet-v2-2tap squeezenet-v2-3tap"

if [ ! -f "$root/ImageSets/val.txt" ]; then
  "$roadsight" data split --root "$root" --val-fraction 0.3 --seed 0
fi
for preset in $presets; do
  run="runs/detect/$preset"
  resume=()
  [ -f "$run/checkpoints/last.pt" ] && resume=(--resume)
  "$roadsight" detect train --config "$preset" --data "$root" --out "$run" --device auto \
    "${resume[@]}" "$@"
  best="$run/checkpoints/best.pt"
  [ -f "$best" ] || best="$run/checkpoints/last.pt"
  "$roadsight" detect val --model "$best" --data "$root" --split val --out "$run/val" \
    | tee "$run/val.txt"
done
echo "tables: runs/detect/*/val.txt"
