#!/usr/bin/env bash
# The shipped checkpoints' fourth world-model stage (session 23; it replaces session 18's detour stage, at the same
# 700 steps): the motion-weighted loss (--policy.motion_loss_weight=10, not in the paper) on the 1,000 detour
# demonstrations merged with 500 push demonstrations, from each checkpoint's three-stage world model, one per core:
#   1. the detour demonstrations (seed 1, 7 min on one core) and push demonstrations of the 48 training pushes (seed 2,
#      4 min on the other core, which trains the inverse dynamics in the 2.5 h budget), merged (merge_demos.py);
#   2. the starts: each shipped checkpoint with its world model put back to the three stages of commit 11a6efa (its
#      inverse dynamics, action statistics and closed-loop config stay the shipped ones);
#   3. the two stages (14 min composed, 12 min monolithic), each shipped with world_model_cpu_ship.sh (the inverse
#      dynamics kept, re-planning every 32 steps); the training log keeps the three stages and the IDM stages.
# Usage: bash benchmarks/recipes/world_model_push_stage_cpu.sh. REVERT=0 (the rebuild of docs/reproduce.md, whose checkpoints hold
#   the three-stage world models and the goal-gap IDM at this point) starts from the shipped checkpoints as they are.
#   Then the README table:
#   bash benchmarks/recipes/full_eval_cpu.sh checkpoints/robodreamer_tabletop_cpu robodreamer_tabletop_cpu 3 (and monolithic).
# Environment: SEED (default 0, the shipped stage): another training seed of the same stage, trained into
#   outputs/wm_push_motion10_sSEED (and _m_sSEED) and not shipped (benchmarks/results/seed_stage4/run.sh); METHODS (default "composed monolithic") trains only
#   the ones named, each on its core; SHIP=0 skips the shipping (the default for SEED != 0).
set -euo pipefail
cd "$(dirname "$0")/../.."
BIN=.venv/bin
SEED=${SEED:-0}
METHODS=${METHODS:-composed monolithic}
SFX=""; [ "$SEED" = 0 ] || SFX=_s$SEED
SHIP=${SHIP:-$([ "$SEED" = 0 ] && echo 1 || echo 0)}
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
# shellcheck source=benchmarks/recipes/stage4_flags.sh
source benchmarks/recipes/stage4_flags.sh
stage4_demos
[ -f outputs/latent/ae/latent_stats.json ] || $BIN/python benchmarks/recipes/export_autoencoder.py checkpoints/robodreamer_tabletop_cpu outputs/latent/ae
mkdir -p outputs/pre_detour
git archive 11a6efa checkpoints/robodreamer_tabletop_cpu checkpoints/monolithic_tabletop_cpu | tar -x -C outputs/pre_detour
start() {  # NAME START DETOUR: the shipped NAME with the three-stage world model of commit 11a6efa, and its training log
  rm -rf "$2" && cp -r "checkpoints/$1" "$2"
  if [ "${REVERT:-1}" = 0 ]; then cp "$2/training_log.txt" "$2/log_from.txt"; return; fi
  $BIN/python - "outputs/pre_detour/checkpoints/$1/model.safetensors" "$2/model.safetensors" <<'PY'
import sys
from safetensors.torch import load_file, save_file
three_stage, shipped = load_file(sys.argv[1]), load_file(sys.argv[2])
# The shipped checkpoint may hold a plan verifier (session 37) that the three-stage one predates; it is kept, as the IDM.
kept = ("planner.inverse_dynamics.", "planner.verifier.")
if missing := sorted(k for k in three_stage if k not in shipped):
    sys.exit(f"{sys.argv[1]} holds tensors that {sys.argv[2]} lacks: {missing[:4]}")
if other := sorted(k for k in shipped if k not in three_stage and not k.startswith(kept)):
    sys.exit(f"{sys.argv[2]} holds world-model tensors that {sys.argv[1]} lacks: {other[:4]}")
save_file({k: v if k.startswith(kept) else three_stage[k] for k, v in shipped.items()}, sys.argv[2],
          metadata={"format": "pt"})
PY
  { git show "11a6efa:checkpoints/$1/training_log.txt"
    echo "# session 23: the detour stage that stood here (benchmarks/recipes/world_model_cpu.sh outputs/$3) was replaced by the stage at the end of this log"
    awk '/inverse dynamics swapped in from outputs\/idm_gap8\//{on=1} /^# session 23: the world model/{on=0} on' "checkpoints/$1/training_log.txt"
    echo "# session 23: the world model above went back to the three stages of commit 11a6efa, with the inverse dynamics above ($2), and a new fourth stage continued it:"; } > "$2/log_from.txt"
}
start robodreamer_tabletop_cpu outputs/wm_start wm_detour_c
start monolithic_tabletop_cpu outputs/mono_start wm_detour_m
F=$STAGE4_FLAGS
if [[ " $METHODS " == *" composed "* ]]; then
  FROM=outputs/wm_start DATA=outputs/detour_push/data taskset -c 0 bash benchmarks/recipes/world_model_cpu.sh \
    "outputs/wm_push_motion10$SFX" 700 compositional "$SEED" 700 $F --policy.grounding_shared=true &
fi
if [[ " $METHODS " == *" monolithic "* ]]; then
  FROM=outputs/mono_start DATA=outputs/detour_push/data taskset -c 1 bash benchmarks/recipes/world_model_cpu.sh \
    "outputs/wm_push_motion10_m$SFX" 700 monolithic "$SEED" 700 $F &
fi
wait
[ "$SHIP" = 1 ] || exit 0
ORACLE=0 REPLAN=32 LOG_FROM=outputs/wm_start/log_from.txt bash benchmarks/recipes/world_model_cpu_ship.sh outputs/wm_push_motion10 keep
ORACLE=0 REPLAN=32 LOG_FROM=outputs/mono_start/log_from.txt bash benchmarks/recipes/world_model_cpu_ship.sh \
  outputs/wm_push_motion10_m keep monolithic_tabletop_cpu
