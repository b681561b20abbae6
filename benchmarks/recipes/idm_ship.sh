#!/usr/bin/env bash
# Ship an inverse-dynamics stage (benchmarks/recipes/idm_cpu.sh) into a shipped checkpoint, with the closed-loop
# settings it is read with, and measure it:
#   1. IDM_OUT's inverse dynamics replaces checkpoints/NAME's (swap_inverse_dynamics.py, which refuses other action
#      and state statistics); the world model is kept; the stage's training log is appended to training_log.txt;
#   2. config.json takes the stage's idm_goal_gap (how its IDM was trained) and FIELDS (the closed loop, JSON values);
#   3. lerobot-eval on 8 unseen instructions x 2 episodes (the recipe's evaluation) -> eval_info.json.
# Usage: bash benchmarks/recipes/idm_ship.sh IDM_OUT NAME [FIELD=VALUE ...]
#   e.g. bash benchmarks/recipes/idm_ship.sh outputs/idm_gap8 robodreamer_tabletop_cpu track_plan=true replan_every=32
set -euo pipefail
cd "$(dirname "$0")/../.."
IDM_OUT=${1:?usage: idm_ship.sh IDM_OUT NAME [FIELD=VALUE ...]}
NAME=${2:?usage: idm_ship.sh IDM_OUT NAME [FIELD=VALUE ...]}
BIN=.venv/bin
DEST=checkpoints/$NAME
IDM="$IDM_OUT/train/checkpoints/last/pretrained_model"
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
for f in "$DEST/model.safetensors" "$IDM/model.safetensors"; do
  test -f "$f" || { echo "missing $f: run idm_cpu.sh first (and ship the world model)" >&2; exit 2; }
done
$BIN/python benchmarks/recipes/swap_inverse_dynamics.py --into "$DEST" --from "$IDM"
{ echo "# inverse-dynamics stage: benchmarks/recipes/idm_cpu.sh $IDM_OUT (lerobot-train, inverse dynamics only)"
  tr '\r' '\n' < "$IDM_OUT/train.log" | sed -n 's/.*\(INFO.*\)/\1/p'; } >> "$DEST/training_log.txt"
$BIN/python - "$DEST/config.json" "$IDM/config.json" "${@:3}" <<'PY'
import dataclasses, json, sys
from pathlib import Path

from lerobot_policy_robodreamer import RoboDreamerConfig

dest, source, fields = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3:]
known = {f.name for f in dataclasses.fields(RoboDreamerConfig)}
config = json.loads(dest.read_text())
config["idm_goal_gap"] = json.loads(source.read_text()).get("idm_goal_gap", 1)
for field in fields:
    key, sep, value = field.partition("=")
    if not sep or key not in known:
        sys.exit(f"FIELD=VALUE expected with a RoboDreamerConfig field (e.g. track_plan=true), got {field!r}")
    config[key] = json.loads(value)
dest.write_text(json.dumps(config, indent=4) + "\n")
PY
$BIN/python -c "from lerobot_policy_robodreamer import RoboDreamerPolicy as P; P.from_pretrained('$DEST')" > /dev/null  # the fields validate
bash benchmarks/recipes/recipe_eval.sh "$DEST" "$IDM_OUT/eval_unseen_$NAME"
