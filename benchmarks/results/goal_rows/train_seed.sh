#!/usr/bin/env bash
# Another training seed of the goal rows' world-model stage (issue 19 asks for two seeds of every row; session 39).
# checkpoints/robodreamer_goal_tabletop_cpu is training seed 0 (world_model_goal_stage_cpu.sh). This trains the same
# stage again with seed SEED and evaluates its three rows on the shipped loop:
#   1. the demonstrations of that stage (the detour and push demonstrations of world_model_push_stage_cpu.sh, merged);
#   2. its start: the committed goal checkpoint's config, processors and inverse dynamics with the world model put
#      back to the three stages of commit 11a6efa, where the goal stage started (its goal encoder and the goal input
#      channels of the U-Net's stem start from this seed's initialisation, as then);
#   3. the stage: 530 steps, the same flags (STAGE4_FLAGS, GOAL_STAGE_FLAGS), on one core;
#   4. the checkpoint OUT/robodreamer_goal_tabletop_cpu_seedSEED: the stage's weights with the committed goal
#      checkpoint's config (refused if they differ in more than how the stage was run), not shipped;
#   5. goal_rows_shipped_loop.sh on it, seeds from 1000 on core 0 and from 2000 on core 1, into RESULTS (default
#      benchmarks/results/goal_rows/train_seedSEED), where
#      `full_eval_pooled.py goal_rows_language goal_rows_goal_image goal_rows_goal_sketch --by-type --sets 1000 2000
#      --results benchmarks/results/goal_rows benchmarks/results/goal_rows/train_seed1` pools both training seeds.
# Usage: bash benchmarks/results/goal_rows/train_seed.sh [OUT=outputs/goal_seed1]   (SEED default 1; TRAIN=0: evaluate only)
set -euo pipefail
cd "$(dirname "$0")/../../.."
SEED=${SEED:-1}
OUT=${1:-outputs/goal_seed$SEED}
BIN=.venv/bin
GOAL=checkpoints/robodreamer_goal_tabletop_cpu
CK=$OUT/robodreamer_goal_tabletop_cpu_seed$SEED
R=${RESULTS:-benchmarks/results/goal_rows/train_seed$SEED}
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
# shellcheck source=benchmarks/recipes/stage4_flags.sh
source benchmarks/recipes/stage4_flags.sh
if [ "${TRAIN:-1}" = 1 ]; then
  stage4_demos
  [ -f outputs/latent/ae/latent_stats.json ] || $BIN/python benchmarks/recipes/export_autoencoder.py checkpoints/robodreamer_tabletop_cpu outputs/latent/ae
  STAGE=$OUT/wm/train/checkpoints/last/pretrained_model  # saved once, at the stage's last step: a rerun skips it
  [ -f "$STAGE/model.safetensors" ] || {
    mkdir -p outputs/pre_detour "$OUT"
    git archive 11a6efa checkpoints/robodreamer_tabletop_cpu | tar -x -C outputs/pre_detour
    rm -rf "$OUT/start" && cp -r "$GOAL" "$OUT/start"
    $BIN/python - "$OUT/start" outputs/pre_detour/checkpoints/robodreamer_tabletop_cpu/model.safetensors <<'PY'
import json, sys
from pathlib import Path
from safetensors.torch import load_file, save_file

start, three_stage_file = Path(sys.argv[1]), sys.argv[2]
goal, three_stage = load_file(start / "model.safetensors"), load_file(three_stage_file)
idm = "planner.inverse_dynamics."
missing = sorted(k for k in three_stage if k not in goal)
if missing:
    sys.exit(f"{three_stage_file} holds tensors the goal checkpoint lacks: {missing[:4]}")
# The three-stage world model (no goal encoder; its stem reads no goal channels) with the goal checkpoint's IDM.
save_file({k: goal[k] if k.startswith(idm) else v for k, v in three_stage.items()}, start / "model.safetensors",
          metadata={"format": "pt"})
cfg = json.loads((start / "config.json").read_text())
cfg.update(goal_modalities=[], goal_image_channels=False, plan_with=["language"])  # the architecture it then had
(start / "config.json").write_text(json.dumps(cfg, indent=4) + "\n")
print(f"{start}: {len(three_stage)} tensors, the world model of {three_stage_file}")
PY
    F=$STAGE4_FLAGS
    # shellcheck disable=SC2086  # flag lists
    FROM=$OUT/start DATA=outputs/detour_push/data taskset -c 0 bash benchmarks/recipes/world_model_cpu.sh \
      "$OUT/wm" 530 compositional "$SEED" 530 $F --policy.grounding_shared=true $GOAL_STAGE_FLAGS; }
  rm -rf "$CK" && cp -r "$STAGE" "$CK"
  $BIN/python - "$CK" "$GOAL" <<'PY'
import dataclasses, json, sys
from pathlib import Path

from lerobot_policy_robodreamer import RoboDreamerConfig

ck, goal = Path(sys.argv[1]), Path(sys.argv[2])
trained, shipped = (json.loads((p / "config.json").read_text()) for p in (ck, goal))
# Fields newer than the committed config load as their defaults from it, so the trained ones must be those.
defaults = json.loads(json.dumps({f.name: getattr(RoboDreamerConfig(), f.name) for f in dataclasses.fields(RoboDreamerConfig)}))
shipped = {k: shipped.get(k, defaults.get(k)) for k in set(trained) | set(shipped)}
# How the stage was run (and what world_model_cpu_ship.sh resets when it ships one); anything else would be another stage.
run = {"pretrained_path", "autoencoder_path", "train_parts", "replan_every"}
other = sorted(k for k in shipped if trained.get(k) != shipped[k] and k not in run)
if other:
    sys.exit(f"{ck}: the stage built another config than {goal}'s: " + ", ".join(f"{k} {trained.get(k)!r} vs {shipped.get(k)!r}" for k in other))
(ck / "config.json").write_text((goal / "config.json").read_text())
print(f"{ck}: {goal}'s config (the same fields but {sorted(run)})")
PY
  { echo "# the goal stage at training seed $SEED: bash benchmarks/results/goal_rows/train_seed.sh $OUT (world_model_cpu.sh, one core, $(lscpu | sed -n "s/^Model name: *//p"))"
    tr '\r' '\n' < "$OUT/wm/train.log" | sed -n 's/.*\(INFO .*\)/\1/p'; } > "$CK/training_log.txt"
  mkdir -p "$R" && cp "$CK/training_log.txt" "$R/goal_stage_training_log.txt"
fi
E=outputs/full_eval_goal_train_seed$SEED  # the eval folders' parent, one per core (SEED below is the episode seed)
GOAL=$CK SEED=1000 RESULTS=$R EVAL_DIR=${E}_a taskset -c 0 \
  bash benchmarks/recipes/goal_rows_shipped_loop.sh "$OUT/rows_1000" &
first=$!
GOAL=$CK SEED=2000 RESULTS=$R/seed2000 EVAL_DIR=${E}_b taskset -c 1 \
  bash benchmarks/recipes/goal_rows_shipped_loop.sh "$OUT/rows_2000" &
second=$!
wait $first; wait $second  # either set's failure fails the script (set -e)
