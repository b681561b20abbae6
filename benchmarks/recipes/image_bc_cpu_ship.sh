#!/usr/bin/env bash
# Ship the Image-BC run of benchmarks/recipes/image_bc_cpu.sh as checkpoints/image_bc_tabletop_cpu: its last checkpoint,
# its training log and the same lerobot-eval as the other shipped checkpoints (8 unseen instructions x 2, seed 1000).
# Usage: bash benchmarks/recipes/image_bc_cpu_ship.sh OUT [NAME=image_bc_tabletop_cpu]
#   OUT: image_bc_cpu.sh's run folder, or a results folder that run.sh KEEP=1 left (RESULTS/seedSEED, with checkpoint/
#   and image_bc_training_log.txt, committed, so that it ships on a machine without outputs/).
#   TRAIN_TIMEOUT (seconds): the budget the run was trained with, for its log's first line (a run folder only).
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT=${1:?usage: image_bc_cpu_ship.sh OUT [NAME]}
NAME=${2:-image_bc_tabletop_cpu}
BIN=.venv/bin
DEST=checkpoints/$NAME
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
if [ -f "$OUT/checkpoint/model.safetensors" ]; then  # a kept results folder: its log already names its command
  SRC=$OUT/checkpoint EVAL_OUT=outputs/${NAME}_ship_eval  # never write the evaluation into the committed folder
  test -f "$OUT/image_bc_training_log.txt" || { echo "missing $OUT/image_bc_training_log.txt beside $SRC" >&2; exit 2; }
else
  SRC="$OUT/train/checkpoints/last/pretrained_model" EVAL_OUT=$OUT/eval_unseen
  test -f "$SRC/model.safetensors" || { echo "missing $SRC/model.safetensors (or $OUT/checkpoint/model.safetensors): run image_bc_cpu.sh, or run.sh with KEEP=1, first" >&2; exit 2; }
fi
mkdir -p "$DEST"
cp "$SRC"/*.json "$SRC"/*.safetensors "$DEST/"
if [ "$SRC" = "$OUT/checkpoint" ]; then
  cp "$OUT/image_bc_training_log.txt" "$DEST/training_log.txt"
else
  RUN=$($BIN/python -c "import json, sys; c = json.load(open(sys.argv[1])); print(c['steps'], c['seed'], c['save_freq'])" "$SRC/train_config.json")
  DATA=$($BIN/python -c "import json, sys; print(json.load(open(sys.argv[1]))['dataset']['root'])" "$SRC/train_config.json")
  BUDGET=${TRAIN_TIMEOUT:+TRAIN_TIMEOUT=$TRAIN_TIMEOUT }  # a run its wall-clock budget stopped ends before its STEPS
  { echo "# Image-BC: DATA=${DATA#"$PWD/"} ${BUDGET}bash benchmarks/recipes/image_bc_cpu.sh $OUT $RUN (lerobot-train, whole network; the last checkpoint: step $(readlink "$OUT/train/checkpoints/last"))"
    tr '\r' '\n' < "$OUT/train.log" | sed -n 's/.*\(INFO .*\)/\1/p'; } > "$DEST/training_log.txt"  # a loss line shares its line with a progress bar
fi
sed -i "s#$PWD/##g" "$DEST/train_config.json"
$BIN/python -c "import json, sys; p = sys.argv[1]; c = json.load(open(p)); c.update(pretrained_path=None); open(p, 'w').write(json.dumps(c, indent=4) + '\n')" "$DEST/config.json"
TASKS=$($BIN/python -c "import importlib.util as u; s=u.spec_from_file_location('t','benchmarks/tabletop_results.py'); m=u.module_from_spec(s); s.loader.exec_module(m); print(','.join(m.eval_instructions(m.load_recipe('cpu'), 'test_unseen')))")
rm -rf "$EVAL_OUT"
$BIN/lerobot-eval --policy.path=$DEST --policy.device=cpu --env.type=robodreamer_tabletop --env.task="$TASKS" \
  --eval.n_episodes=2 --eval.batch_size=2 --eval.use_async_envs=false --output_dir="$EVAL_OUT" --seed=1000 \
  --env.reward_type=progress
sed "s#$PWD/##g" "$EVAL_OUT/eval_info.json" > "$DEST/eval_info.json"
