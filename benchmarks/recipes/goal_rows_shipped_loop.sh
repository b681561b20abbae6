#!/usr/bin/env bash
# The paper's goal rows (t, t + goal image, t + goal sketch) on the shipped loop (issue 19, session 38).
# checkpoints/robodreamer_goal_tabletop_cpu is session 24's: its world model's fourth stage was trained with the goal
# image and the goal sketch as components, on the same data and wall clock as the language-only stage, and its loop is
# session 24's. This copies it and gives it the shipped composed checkpoint's decoder and loop, so the three rows
# differ only in what the world model is conditioned on:
#   - the inverse dynamics (benchmarks/recipes/swap_inverse_dynamics.py);
#   - the plan verifier's tensors and 8 plans per re-plan (plan_select=verifier);
#   - the sampler (5 DDIM steps, guidance 2, the verb phrase weighed 2:1) and the gripper prior per verb.
# The goal checkpoint's world model keeps its own stages: it has not had the shipped one's later loop-states stage.
# Then lerobot-eval, every instruction of both sets, 3 episodes each, at seeds from SEED.
# Usage: bash benchmarks/recipes/goal_rows_shipped_loop.sh [OUT=outputs/goal_rows]
# Environment: SEED (default 1000), RESULTS (default benchmarks/results/goal_rows[/seedSEED]), SETS, EVAL_DIR (full_eval_cpu.sh's),
#   ROWS (default "language goal_image goal_sketch"), BUILD=0 reuses OUT's copy, GOAL (default
#   checkpoints/robodreamer_goal_tabletop_cpu): the goal checkpoint to copy, e.g. another training seed of its stage
#   (benchmarks/results/goal_rows/train_seed.sh).
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${1:-outputs/goal_rows}
SEED=${SEED:-1000}
TAG=$([ "$SEED" = 1000 ] && echo "" || echo "_seed$SEED")
SUB=$([ "$SEED" = 1000 ] && echo "" || echo "/seed$SEED")  # full_eval_pooled.py's layout: --sets 1000 2000 pools them
export RESULTS=${RESULTS:-benchmarks/results/goal_rows$SUB} SEED
BIN=${BIN:-.venv/bin}
GOAL=${GOAL:-checkpoints/robodreamer_goal_tabletop_cpu}
CK=$OUT/robodreamer_goal_shipped_loop
SHIPPED=checkpoints/robodreamer_tabletop_cpu
if [ "${BUILD:-1}" = 1 ]; then
  mkdir -p "$OUT" && rm -rf "$CK" && cp -r "$GOAL" "$CK"
  $BIN/python benchmarks/recipes/swap_inverse_dynamics.py --into "$CK" --from "$SHIPPED"
  $BIN/python - "$CK" "$SHIPPED" <<'PY'  # the shipped verifier and sampler, with the tools that wrote them there
import json, sys
from pathlib import Path

sys.path.insert(0, "benchmarks/recipes")
from checkpoint_files import write_config_fields

from lerobot_policy_robodreamer import RoboDreamerPolicy
from lerobot_robodreamer.plan_verifier_training import write_into_checkpoint

into, shipped = Path(sys.argv[1]), Path(sys.argv[2])
source = RoboDreamerPolicy.from_pretrained(shipped)
loop = ("num_inference_steps", "guidance_scale", "component_weights", "held_gripper", "apply_held_gripper")
write_into_checkpoint(into, source.planner.verifier, source.config.plan_samples,
                      f"# session 38: {shipped}'s inverse dynamics, plan verifier and loop fields ({', '.join(loop)}) "
                      "swapped in (benchmarks/recipes/goal_rows_shipped_loop.sh)")
write_config_fields(into, {k: v for k, v in json.loads((shipped / "config.json").read_text()).items() if k in loop})
print(f"{into}: the plan verifier ({source.config.plan_samples} plans) and {len(loop)} loop fields of {shipped}")
PY
fi
RENAME='--rename_map={"observation.images.image": "observation.image"}'
for row in ${ROWS:-language goal_image goal_sketch}; do
  case $row in
    language) bash benchmarks/recipes/full_eval_cpu.sh "$CK" "goal_rows_language$TAG" 3 '--policy.plan_with=[language]' ;;
    goal_image|goal_sketch) bash benchmarks/recipes/full_eval_cpu.sh "$CK" "goal_rows_$row$TAG" 3 --env.goal_image=true \
      "$RENAME" "--policy.plan_with=[language,$row]" ;;
    *) echo "ROWS: unknown row '$row'; expected language, goal_image or goal_sketch" >&2; exit 2 ;;
  esac
done
