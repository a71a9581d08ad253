#!/usr/bin/env bash
# Check a GPU machine in about 5 minutes: training images/s of squeezenet-v1 at 1248x384
# (200 steps of batch 20, synthetic frames) and batch-1 FPS of every detect preset in fp32 and
# fp16 next to the document's Table 3.1 FPS on a Titan Xp; prints one table.
#
#   scripts/gpu_check.sh                  # on a machine with a GPU (cuda)
#   scripts/gpu_check.sh --device cpu --quick   # checks the script itself, tiny sizes
#
# PYTHON picks the interpreter (default: python3 with roadsight installed).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
exec timeout 600 "${PYTHON:-python3}" "$here/gpu_check.py" "$@"
