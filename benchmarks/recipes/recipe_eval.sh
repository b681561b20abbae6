#!/usr/bin/env bash
# The recipe's own evaluation of a shipped checkpoint (what its eval_info.json holds): lerobot-eval on the CPU recipe's
# 8 unseen instructions x 2 episodes, seeds from 1000, batch 2, progress reward; the folder keeps the videos and
# DEST/eval_info.json gets its summary (repository paths made relative).
# Usage: bash benchmarks/recipes/recipe_eval.sh DEST EVAL_OUT   (idm_ship.sh calls it; the rebuild list of docs/reproduce.md after a config change)
set -euo pipefail
cd "$(dirname "$0")/../.."
DEST=${1:?usage: recipe_eval.sh DEST EVAL_OUT}
EVAL_OUT=${2:?usage: recipe_eval.sh DEST EVAL_OUT}
BIN=.venv/bin
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
TASKS=$($BIN/python -c "import importlib.util as u; s=u.spec_from_file_location('t','benchmarks/tabletop_results.py'); m=u.module_from_spec(s); s.loader.exec_module(m); print(','.join(m.eval_instructions(m.load_recipe('cpu'), 'test_unseen')))")
rm -rf "$EVAL_OUT"
$BIN/lerobot-eval --policy.path="$DEST" --policy.device=cpu --env.type=robodreamer_tabletop --env.task="$TASKS" \
  --eval.n_episodes=2 --eval.batch_size=2 --eval.use_async_envs=false --output_dir="$EVAL_OUT" --seed=1000 \
  --env.reward_type=progress
sed "s#$PWD/##g" "$EVAL_OUT/eval_info.json" > "$DEST/eval_info.json"
