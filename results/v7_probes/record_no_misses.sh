#!/bin/bash
# v6's record stage for a task, with no planted misses (--miss-fraction 0): same seeds 0-199, DART 0.5, cameras, FP k_f 0.015.
cd /work/main
for task in "$@"; do
  echo "== record $task $(date -u +%T)"
  MUJOCO_GL=egl .venv/bin/gelloforce record --task $task --episodes 200 --operator scripted --controller fp --k-f 0.015 \
    --cameras wrist:48x64,scene:48x64 --seed-start 0 --dart 0.5 --miss-fraction 0 --workers 2 --no-progress-bar \
    --out ${DATA:-/work/p44/data}/$task 2>&1 | tail -3
  echo "== done $task $(date -u +%T)"
done
