#!/usr/bin/env bash
# Ship the IDM stage of benchmarks/recipes/idm_cpu.sh into checkpoints/robodreamer_tabletop_cpu and measure it:
#   1. the stage's pretrained_model replaces the checkpoint's files (its world model is the shipped one, bit
#      for bit); its training log is appended to training_log.txt as the last stage;
#   2. lerobot-eval on 8 unseen instructions x 2 episodes (the recipe's row-a evaluation) -> eval_info.json;
#   3. the closed loop on oracle plans, exact and degraded (pixel noise, blur), 8 instructions x 4 episodes per
#      set; the tolerance plot.
# Usage: bash benchmarks/recipes/idm_cpu_ship.sh [OUT=outputs/idm]
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${1:-outputs/idm}
BIN=.venv/bin
DEST=checkpoints/robodreamer_tabletop_cpu
SRC="$OUT/train/checkpoints/last/pretrained_model"
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
test -f "$SRC/model.safetensors" || { echo "no IDM stage at $SRC: run benchmarks/recipes/idm_cpu.sh first" >&2; exit 2; }
if ! grep -q "IDM stage of benchmarks/recipes/idm_cpu.sh" "$DEST/training_log.txt"; then
  for f in config.json model.safetensors train_config.json policy_preprocessor.json policy_postprocessor.json \
           policy_preprocessor_step_6_normalizer_processor.safetensors policy_postprocessor_step_0_unnormalizer_processor.safetensors; do
    cp "$SRC/$f" "$DEST/$f"
  done
  { echo "# last stage: the IDM stage of benchmarks/recipes/idm_cpu.sh (lerobot-train, inverse dynamics only, frame_stride 4)"
    tr '\r' '\n' < "$OUT/train.log" | sed -n 's/.*\(INFO.*\)/\1/p'; } >> "$DEST/training_log.txt"
  sed -i "s#$PWD/##g" "$DEST/train_config.json"
  # the stage's source path and train_parts are how it was trained, not the model: fine-tuning from the shipped
  # checkpoint trains both parts by default, as a fresh policy does
  $BIN/python -c "import json, sys; p = sys.argv[1]; c = json.load(open(p)); c.update(pretrained_path=None, train_parts=['world_model', 'inverse_dynamics']); open(p, 'w').write(json.dumps(c, indent=4) + '\n')" "$DEST/config.json"
fi
TASKS=$($BIN/python -c "import importlib.util as u; s=u.spec_from_file_location('t','benchmarks/tabletop_results.py'); m=u.module_from_spec(s); s.loader.exec_module(m); print(','.join(m.eval_instructions(m.load_recipe('cpu'), 'test_unseen')))")
if [ ! -f "$OUT/eval_unseen/eval_info.json" ]; then
$BIN/lerobot-eval --policy.path=$DEST --policy.device=cpu --env.type=robodreamer_tabletop --env.task="$TASKS" \
  --eval.n_episodes=2 --eval.batch_size=2 --eval.use_async_envs=false --output_dir="$OUT/eval_unseen" --seed=1000 \
  --env.reward_type=progress --policy.plan_with=[language]
fi
sed "s#$PWD/##g" "$OUT/eval_unseen/eval_info.json" > "$DEST/eval_info.json"
$BIN/python benchmarks/tabletop_oracle_plans.py --checkpoint $DEST --plans oracle --episodes-per-instruction 4 \
  --degrade noise:0.3 noise:0.6 blur:0.7 blur:1.5 --out benchmarks/results/tabletop_oracle_plans_idm_cpu.json
# The world model's own plans join the plot (--plans model --plan-error into a second report, passed here too) once a
# world model at this layout ships: the present one imagines a frame every 8 steps (docs/results.md).
$BIN/python benchmarks/tabletop_plan_tolerance.py benchmarks/results/tabletop_oracle_plans_idm_cpu.json \
  --plot docs/results/plan_tolerance.png
