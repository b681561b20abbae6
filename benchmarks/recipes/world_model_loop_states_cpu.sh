#!/usr/bin/env bash
# A world-model stage on the shipped loop's own states (not in the paper, session 34): the world model learns what
# the expert does from where the composed checkpoint's closed loop, on its own plans, left the scene (hovering over a
# goal, at the wrong block), beside the IDM's expert demonstrations so that the rest is kept.
#   1. DEMOS recovery demonstrations with model-plan lead-ins (policy_recovery_demos.py --plans model: the loop for
#      0-48 steps, then the expert finishing), half on each core (demonstration seeds DEMO_SEED, DEMO_SEED + 1);
#      LEADINS=DATASET instead reuses lead-in demonstrations already made (session 36: the recovery IDM stage's 500
#      oracle-plan lead-ins, outputs/idm_recovery/recovery, which both models share and the chain has made by then, so
#      the stage makes no demonstrations of its own and fits the 2.5-hour budget);
#   2. merged with the IDM's 2,000 demonstrations (IDM_DATA, default outputs/idm3/data, rebuilt by demos_cpu.sh) and,
#      with PUSHES=1, the fourth stage's 500 push demonstrations (outputs/pushdemos/data, world_model_push_stage_cpu.sh's
#      command), which the stage otherwise forgets;
#   3. STEPS (default 400) of the world model alone from the checkpoint, with the fourth stage's flags
#      (stage4_flags.sh), on the checkpoint's own frame autoencoder (export_autoencoder.py), seed SEED, on both cores.
# Usage: bash benchmarks/recipes/world_model_loop_states_cpu.sh [OUT=outputs/wm_loop_states] [STEPS=400] [SEED=0]
# Then pair it: benchmarks/results/wm_loop_states/README.md.
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${1:-outputs/wm_loop_states}
STEPS=${2:-400}
SEED=${3:-0}
DEMOS=${DEMOS:-500}
DEMO_SEED=${DEMO_SEED:-40}
IDM_DATA=${IDM_DATA:-outputs/idm3/data}
FROM=${FROM:-checkpoints/robodreamer_tabletop_cpu}
BIN=.venv/bin
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
# shellcheck source=benchmarks/recipes/stage4_flags.sh
source benchmarks/recipes/stage4_flags.sh
# shellcheck source=benchmarks/recipes/jobs.sh
source benchmarks/recipes/jobs.sh
mkdir -p "$OUT"
if [ ! -f "$OUT/data/meta/info.json" ]; then
  bash benchmarks/recipes/demos_cpu.sh "$IDM_DATA"
  if [ -n "${LEADINS:-}" ]; then
    [ -f "$LEADINS/meta/info.json" ] || { echo "LEADINS=$LEADINS: not a LeRobotDataset (no meta/info.json); make it with idm_policy_recovery_cpu.sh" >&2; exit 2; }
    LOOPS=("$LEADINS")
  else
    LOOPS=("$OUT/loop0" "$OUT/loop1")
    for k in 0 1; do
      [ -f "$OUT/loop$k/meta/info.json" ] || { rm -rf "$OUT/loop$k" "$OUT/loop$k.work"
        taskset -c $k $BIN/python benchmarks/recipes/policy_recovery_demos.py --checkpoint "$FROM" --plans model \
          --episodes $((DEMOS / 2)) --seed $((DEMO_SEED + k)) --output "$OUT/loop$k" > "$OUT/loop$k.log" 2>&1 & }
    done
    wait_jobs "$OUT/loop0.log" "$OUT/loop1.log"
  fi
  EXTRA=()
  if [ "${PUSHES:-0}" = 1 ]; then
    # shellcheck disable=SC2086  # STAGE4_DEMOS is a list of flags
    [ -f outputs/pushdemos/data/meta/info.json ] || $BIN/robodreamer-make-demos --split "$(stage4_pushes)" --episodes 500 \
      --seed 2 $STAGE4_DEMOS --output outputs/pushdemos/data
    EXTRA=(outputs/pushdemos/data)
  fi
  rm -rf "$OUT/data"
  $BIN/python benchmarks/recipes/merge_demos.py "$OUT/data" "$IDM_DATA" "${LOOPS[@]}" "${EXTRA[@]}" --statistics-from "$FROM"
fi
[ -f "$OUT/ae/latent_stats.json" ] || $BIN/python benchmarks/recipes/export_autoencoder.py "$FROM" "$OUT/ae"
# COMPOSITION=monolithic (with FROM=checkpoints/monolithic_tabletop_cpu and its own loop's demonstrations) is the
# paper's baseline's stage; the composed model adds the shared grounding canvas, as in its fourth stage.
COMPOSITION=${COMPOSITION:-compositional}
SHARED=$([ "$COMPOSITION" = compositional ] && echo "--policy.grounding_shared=true" || echo "")
# shellcheck disable=SC2086  # STAGE4_FLAGS is a list of flags
OMP_NUM_THREADS=2 AE="$OUT/ae" DATA="$OUT/data" FROM="$FROM" bash benchmarks/recipes/world_model_cpu.sh "$OUT" "$STEPS" \
  "$COMPOSITION" "$SEED" "$STEPS" $STAGE4_FLAGS $SHARED
