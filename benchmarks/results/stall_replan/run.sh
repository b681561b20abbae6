#!/usr/bin/env bash
# The stall re-plan (session 28, not in the paper): read off the fourth stage's demonstrations by
# benchmarks/recipes/stall_replan.py, measured three ways (~50 min on two cores):
#   1. paired (benchmarks/tabletop_paired_loop.py): the shipped checkpoint without it (A) and with it (B) on the same
#      episodes with the same per-episode plan noise, every instruction, 3 episodes, seeds from 1000;
#   2. the shipped rows: full_eval_cpu.sh of both RoboDreamer checkpoints, which hold it (the README table);
#   3. the fourth stage's other training seeds (the copies of gripper_prior/run_seeds.sh, which hold the prior) with
#      it too, so that the rows pool over training seeds as before.
# PARTS (default "paired seeds"): which of 1 and 3 to run (NAMES: the checkpoints of 1); 2 is `bash benchmarks/recipes/full_eval_cpu.sh
# checkpoints/<name> <name> 3` for the two checkpoints. Needs the outputs of gripper_prior/run_seeds.sh.
set -euo pipefail
cd "$(dirname "$0")/../../.."
BIN=.venv/bin
R=benchmarks/results/stall_replan
DATA=${DATA:-outputs/detour_push/data}
PARTS=${PARTS:-paired seeds}
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
# shellcheck source=benchmarks/recipes/stage4_flags.sh
source benchmarks/recipes/stage4_flags.sh
if [[ " $PARTS " == *" paired "* ]]; then
  mkdir -p outputs/pre_stall  # A: the checkpoints as they were before the re-plan (commit 302b7ef)
  git archive 302b7ef checkpoints/robodreamer_tabletop_cpu checkpoints/monolithic_tabletop_cpu | tar -x -C outputs/pre_stall
  for name in ${NAMES:-robodreamer_tabletop_cpu monolithic_tabletop_cpu}; do
    # B: A with the shipped checkpoint's three stall fields
    on=$($BIN/python -c "import json; c = json.load(open('checkpoints/$name/config.json')); print(' '.join(f'--set {k}={c[k]!r}' for k in ('stall_replan_steps', 'stall_replan_distance', 'stall_gripper_closed_above')))")
    core=0
    for set in test_seen test_unseen; do
      # shellcheck disable=SC2086  # on is a list of flags
      taskset -c $core $BIN/python benchmarks/tabletop_paired_loop.py --checkpoint outputs/pre_stall/checkpoints/$name \
        --instructions $set --episodes-per-instruction 3 --seed 1000 $on --out "$R/paired_${name}_$set.json" \
        > "outputs/paired_${name}_$set.log" &
      core=$((1 - core))
    done
    wait
  done
fi
if [[ " $PARTS " == *" seeds "* ]]; then
  : > "$R/stall_replan_seeds.txt"
  for n in composed_seed1 composed_seed2 monolithic_seed1 monolithic_seed2; do
    [ -f "outputs/gp/$n/config.json" ] || { echo "outputs/gp/$n: run gripper_prior/run_seeds.sh first" >&2; exit 1; }
    rm -rf "outputs/gp/${n}_stall" && cp -r "outputs/gp/$n" "outputs/gp/${n}_stall"
    $BIN/python benchmarks/recipes/stall_replan.py "$DATA" "outputs/gp/${n}_stall" >> "$R/stall_replan_seeds.txt"
  done
  ev() {  # CORE NAME
    # shellcheck disable=SC2086  # SHIPPED_LOOP is a list of flags
    RESULTS=$R taskset -c "$1" bash benchmarks/recipes/full_eval_cpu.sh "outputs/gp/${2}_stall" "${2}_stall" 3 $SHIPPED_LOOP
  }
  { ev 0 composed_seed1; ev 0 monolithic_seed1; } &
  { ev 1 composed_seed2; ev 1 monolithic_seed2; } &
  wait
fi
