#!/usr/bin/env bash
# A second training seed of the shipped loop-states world-model stage through lerobot-eval, on the README's four sets
# (issue 19 asks for two training seeds). The checkpoint is the shipped one with the seed-1 stage's weights: the stage
# trains the world model alone, so its inverse dynamics, statistics and loop are the shipped ones.
#   KIND=composed (default): STAGE, default outputs/wm_leadins_c1 (the shipped stage of session 36), from
#     LEADINS=outputs/idm_recovery/recovery FROM=<the composed checkpoint before the stage> PUSHES=1 \
#       bash benchmarks/recipes/world_model_loop_states_cpu.sh outputs/wm_leadins_c1 600 1
#     with data linked to outputs/wm_leadins_c's; session 35's stage on model-plan lead-ins was STAGE=outputs/wm_loop_states_p1
#     (PUSHES=1 ... outputs/wm_loop_states_p1 800 1; its reports are in ../model_leadins/seed1);
#   KIND=monolithic: STAGE, default outputs/wm_leadins_m1, the same with FROM=<the monolithic checkpoint before the
#     stage> COMPOSITION=monolithic ... outputs/wm_leadins_m1 600 1 (session 35's: outputs/wm_loop_states_m1, 800 steps).
#   The checkpoints before the stage: git archive 6d1c50c checkpoints/robodreamer_tabletop_cpu checkpoints/monolithic_tabletop_cpu.
# Writes benchmarks/results/wm_loop_states/seed1/[seed2000|seed3000|layout_seed/]full_eval_<name>*.json; pool them with
#   python benchmarks/full_eval_pooled.py robodreamer_tabletop_cpu monolithic_tabletop_cpu --results benchmarks/results/wm_loop_states/seed1
set -euo pipefail
cd "$(dirname "$0")/../../../.."
KIND=${KIND:-composed}
case $KIND in composed|monolithic) ;; *) echo "KIND must be composed or monolithic, got '$KIND'" >&2; exit 2;; esac
NAME=$([ "$KIND" = composed ] && echo robodreamer_tabletop_cpu || echo monolithic_tabletop_cpu)
STAGE=${STAGE:-$([ "$KIND" = composed ] && echo outputs/wm_leadins_c1 || echo outputs/wm_leadins_m1)}
CK=outputs/s35/ck/$KIND"_wm_seed1"
R=${R:-benchmarks/results/wm_loop_states/seed1}  # session 37: R=benchmarks/results/plan_verifier/seed1 for the verifier's checkpoints
export OMP_NUM_THREADS=1 EVAL_DIR=outputs/full_eval/wm_seed1  # its own eval folders: the shipped runs may go at the same time
rm -rf "$CK" && mkdir -p "$(dirname "$CK")" "$R"/{seed2000,seed3000,layout_seed}
cp -r "checkpoints/$NAME" "$CK"
# The stage's world model; every tensor it does not train (the plan verifier's, written after the stage by
# robodreamer-train-verifier) stays the shipped checkpoint's.
.venv/bin/python - "$STAGE/train/checkpoints/last/pretrained_model/model.safetensors" "$CK/model.safetensors" <<'PY'
import sys
from safetensors.torch import load_file, save_file
stage, shipped = load_file(sys.argv[1]), load_file(sys.argv[2])
save_file({**shipped, **stage}, sys.argv[2], metadata={"format": "pt"})
PY
( RESULTS=$R taskset -c 0 bash benchmarks/recipes/full_eval_cpu.sh "$CK" $NAME 3
  SEED=2000 RESULTS=$R/seed2000 taskset -c 0 bash benchmarks/recipes/full_eval_cpu.sh "$CK" ${NAME}_seed2000 3 ) &
( SEED=3000 RESULTS=$R/seed3000 taskset -c 1 bash benchmarks/recipes/full_eval_cpu.sh "$CK" ${NAME}_seed3000 3
  RESULTS=$R/layout_seed taskset -c 1 bash benchmarks/recipes/full_eval_cpu.sh "$CK" ${NAME}_layouts 3 --env.layout_seed=instruction ) &
wait
