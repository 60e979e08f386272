#!/bin/bash
# Dev-seed probe for v7: a v6 leg's recipe trained 12000 steps vs the v6 run itself.
# Development seeds 1000-1019 (eval's default), the experiment's rollout settings.
cd /work/main
OUT=results/v7_probes/eval
mkdir -p $OUT
task=$1
V6=runs/table1_cpu_v6/runs/$task/position/seed0
P12=/work/probe/runs/${task}_position_seed0_12k  # python results/v7_probes/train_long.py $task/position/seed0 12000 $P12
# The second probe: v6's recipe on demonstrations recorded without planted misses (record_no_misses.sh)
# python results/v7_probes/train_long.py $task/position/seed0 6000 $NOMISS /work/p44/data/$task
NOMISS=/work/p44/runs/${task}_position_seed0_nomiss
common="--task $task --rollouts 20 --ensemble-decay 0.1 --max-seconds 25 --rollout-mode leader --rollout-batch 4 --no-progress-bar --device cpu"
for spec in "$V6 last v6_6k_last" "$V6 selected v6_6k_selected" "$P12 last 12k_last" "$NOMISS last nomiss_6k_last"; do
  set -- $spec
  [ -d $1 ] || continue
  [ -f $OUT/${task}__$3.json ] && continue
  echo "== $task $3 ($1 --policy $2) $(date -u +%T)"
  OMP_NUM_THREADS=1 MUJOCO_GL=egl .venv/bin/gelloforce eval --run $1 --policy $2 $common --out $OUT/${task}__$3.json | tail -2
done
