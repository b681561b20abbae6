#!/usr/bin/env bash
# The stall re-plan (session 28, not in the paper; off in the shipped checkpoints): read off the fourth stage's
# demonstrations by benchmarks/recipes/stall_replan.py into copies of the two RoboDreamer checkpoints
# (outputs/gp/stall_composed, outputs/gp/stall_monolithic), then measured two ways (~35 min on two cores):
#   1. paired (benchmarks/tabletop_paired_loop.py): the shipped checkpoint (A) against itself with the copy's three
#      stall fields (B), on the same episodes with the same per-episode plan noise: every instruction, 3 episodes,
#      seeds from 1000 -> paired_<checkpoint>_<set>.json;
#   2. lerobot-eval of the copies, as the shipped rows are made -> full_eval_<composed|monolithic>_stall_replan.json.
# PARTS (default "paired eval") picks the parts; NAMES (default both) the checkpoints.
set -euo pipefail
cd "$(dirname "$0")/../../.."
BIN=.venv/bin
R=benchmarks/results/stall_replan
DATA=${DATA:-outputs/detour_push/data}
PARTS=${PARTS:-paired eval}
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
short() { [ "$1" = robodreamer_tabletop_cpu ] && echo composed || echo monolithic; }
for name in ${NAMES:-robodreamer_tabletop_cpu monolithic_tabletop_cpu}; do
  copy=outputs/gp/stall_$(short "$name")
  rm -rf "$copy" && cp -r "checkpoints/$name" "$copy"
  $BIN/python benchmarks/recipes/stall_replan.py "$DATA" "$copy"
  if [[ " $PARTS " == *" paired "* ]]; then
    on=$($BIN/python -c "import json; c = json.load(open('$copy/config.json')); print(' '.join(f'--set {k}={c[k]!r}' for k in ('stall_replan_steps', 'stall_replan_distance', 'stall_gripper_closed_above')))")
    core=0
    for set in test_seen test_unseen; do
      # shellcheck disable=SC2086  # on is a list of flags
      taskset -c $core $BIN/python benchmarks/tabletop_paired_loop.py --checkpoint "checkpoints/$name" --instructions $set \
        --episodes-per-instruction 3 --seed 1000 $on --out "$R/paired_${name}_$set.json" > "outputs/paired_${name}_$set.log" &
      core=$((1 - core))
    done
    wait
  fi
  if [[ " $PARTS " == *" eval "* ]]; then
    core=0
    for set in test_unseen test_seen; do
      RESULTS=$R SETS=$set taskset -c $core bash benchmarks/recipes/full_eval_cpu.sh "$copy" "$(short "$name")_stall_replan_$set" 3 &
      core=$((1 - core))
    done
    wait
  fi
done
