#!/usr/bin/env bash
# Ship a latent world-model stage (benchmarks/recipes/world_model_cpu.sh) with an inverse-dynamics stage
# (benchmarks/recipes/idm_cpu.sh) as one checkpoint, and measure it:
#   1. WM_OUT's last checkpoint becomes checkpoints/NAME; IDM_OUT's inverse dynamics is swapped in
#      (swap_inverse_dynamics.py); both stages' training logs are appended to training_log.txt;
#   2. the config forgets how it was trained (pretrained_path, train_parts, autoencoder_path: the autoencoder's
#      weights are in model.safetensors), so fine-tuning from it trains both parts, as a fresh policy does;
#   3. lerobot-eval on 8 unseen instructions x 2 episodes (the recipe's evaluation) -> eval_info.json;
#   4. the closed loop on oracle plans, exact, through the checkpoint's own autoencoder and degraded (pixel noise,
#      blur, for the composed checkpoint), 8 instructions x 4 episodes per set -> benchmarks/results/tabletop_oracle_plans_NAME.json.
# Usage: bash benchmarks/recipes/world_model_cpu_ship.sh WM_OUT IDM_OUT [NAME=robodreamer_tabletop_cpu]
#   WM_OUT may be a chain of world-model stages, STAGE1:STAGE2:..., each started from the one before (FROM): the
#   last one's checkpoint is shipped and every stage's log is appended in order. IDM_OUT=keep keeps the inverse
#   dynamics the world-model stages carried from their first FROM checkpoint (no swap).
# Environment: ORACLE=0 skips step 4 (its report depends on the inverse dynamics and the autoencoder only, so a new
#   world model on the same ones leaves it as it was). LOG_FROM: the training log the new one continues (default
#   checkpoints/NAME/training_log.txt; the first FROM checkpoint's log when the chain started from another one).
#   REPLAN: the shipped closed loop's re-planning period in steps (replan_every; default: the training config's).
#   The pre- and postprocessor (the action and state statistics) come from the inverse dynamics' checkpoint.
set -euo pipefail
cd "$(dirname "$0")/../.."
WM_OUT=${1:?usage: world_model_cpu_ship.sh WM_OUT IDM_OUT [NAME]}
IDM_OUT=${2:?usage: world_model_cpu_ship.sh WM_OUT IDM_OUT [NAME]}
NAME=${3:-robodreamer_tabletop_cpu}
BIN=.venv/bin
DEST=checkpoints/$NAME
IFS=: read -r -a STAGES <<< "$WM_OUT"
SRC="${STAGES[-1]}/train/checkpoints/last/pretrained_model"
IDM="$IDM_OUT/train/checkpoints/last/pretrained_model"
[ "$IDM_OUT" = keep ] && IDM="$SRC"
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
for f in "$SRC/model.safetensors" "$IDM/model.safetensors"; do
  test -f "$f" || { echo "missing $f: run world_model_cpu.sh and idm_cpu.sh first" >&2; exit 2; }
done
mkdir -p "$DEST"
# The normalizer's action and state statistics belong to the inverse dynamics (the world model reads unnormalized
# images): they come from IDM_OUT's checkpoint when its IDM is swapped in. With keep, the stages' checkpoints already
# hold their FROM's (world_model_cpu.sh puts them back), and SRC's are copied below.
STATS=$(mktemp -d)
trap 'rm -rf "$STATS"' EXIT
cp "$IDM"/policy_*processor*.safetensors "$IDM"/policy_*processor.json "$STATS/"
previous=""
LOG_FROM=${LOG_FROM:-$DEST/training_log.txt}
[ -f "$LOG_FROM" ] && previous=$(cat "$LOG_FROM")
for f in config.json model.safetensors train_config.json policy_preprocessor.json policy_postprocessor.json \
         policy_preprocessor_step_6_normalizer_processor.safetensors policy_postprocessor_step_0_unnormalizer_processor.safetensors; do
  cp "$SRC/$f" "$DEST/$f"
done
cp "$STATS"/* "$DEST/"
{ [ -n "$previous" ] && printf '%s\n' "$previous"
  for stage in "${STAGES[@]}"; do
    echo "# world-model stage: benchmarks/recipes/world_model_cpu.sh $stage (lerobot-train, latent world model only)"
    tr '\r' '\n' < "$stage/train.log" | sed -n 's/.*\(INFO.*\)/\1/p'
  done
  if [ "$IDM_OUT" = keep ]; then
    echo "# inverse dynamics kept from the first world-model stage's FROM checkpoint (its stage is in the log above)"
  else
    echo "# inverse-dynamics stage: benchmarks/recipes/idm_cpu.sh $IDM_OUT (lerobot-train, inverse dynamics only)"
    tr '\r' '\n' < "$IDM_OUT/train.log" | sed -n 's/.*\(INFO.*\)/\1/p'
  fi; } > "$DEST/training_log.txt.new"
mv "$DEST/training_log.txt.new" "$DEST/training_log.txt"
[ "$IDM_OUT" = keep ] || $BIN/python benchmarks/recipes/swap_inverse_dynamics.py --into "$DEST" --from "$IDM"
sed -i "s#$PWD/##g" "$DEST/train_config.json"
$BIN/python -c "import json, sys; p = sys.argv[1]; c = json.load(open(p)); c.update(pretrained_path=None, autoencoder_path=None, train_parts=['world_model', 'inverse_dynamics']); c.update({'replan_every': int(sys.argv[2])} if sys.argv[2] else {}); open(p, 'w').write(json.dumps(c, indent=4) + '\n')" "$DEST/config.json" "${REPLAN:-}"
TASKS=$($BIN/python -c "import importlib.util as u; s=u.spec_from_file_location('t','benchmarks/tabletop_results.py'); m=u.module_from_spec(s); s.loader.exec_module(m); print(','.join(m.eval_instructions(m.load_recipe('cpu'), 'test_unseen')))")
EVAL_OUT="${STAGES[-1]}/eval_unseen"
rm -rf "$EVAL_OUT"
$BIN/lerobot-eval --policy.path=$DEST --policy.device=cpu --env.type=robodreamer_tabletop --env.task="$TASKS" \
  --eval.n_episodes=2 --eval.batch_size=2 --eval.use_async_envs=false --output_dir="$EVAL_OUT" --seed=1000 \
  --env.reward_type=progress
sed "s#$PWD/##g" "$EVAL_OUT/eval_info.json" > "$DEST/eval_info.json"
[ "${ORACLE:-1}" = 0 ] && exit 0
DEGRADE=autoencoder
[ "$NAME" = robodreamer_tabletop_cpu ] && DEGRADE="autoencoder noise:0.3 noise:0.6 blur:0.7 blur:1.5"  # the tolerance set
# shellcheck disable=SC2086  # DEGRADE is a list of specs
$BIN/python benchmarks/tabletop_oracle_plans.py --checkpoint $DEST --plans oracle --episodes-per-instruction 4 \
  --degrade $DEGRADE --out "benchmarks/results/tabletop_oracle_plans_$NAME.json"
# The tolerance plot takes this report and the world model's own plans: docs/results.md, "Tolerance to imperfect plans".
