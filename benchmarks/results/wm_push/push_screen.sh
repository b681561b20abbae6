#!/usr/bin/env bash
# The closed loop on test_unseen's 12 pushes x 3 episodes (seeds from 1000, batch 1) for one checkpoint, on one core,
# with the shipped loop (track_plan, re-plan every 32 steps, lookahead 7) unless FLAGS say otherwise (session 23).
# Usage: bash benchmarks/results/wm_push/push_screen.sh CORE NAME CHECKPOINT [FLAGS...] -> outputs/wm_push/NAME, and row
#   NAME of benchmarks/results/wm_push/push_screen_summary.json
set -u
cd "$(dirname "$0")/../../.."
export MUJOCO_GL=egl HF_HUB_OFFLINE=1 OMP_NUM_THREADS=1
core=$1; name=$2; ckpt=$3; shift 3
PUSHES=$(.venv/bin/python -c "
from lerobot_robodreamer.envs.split import split_instructions
print(','.join(i.text for i in split_instructions('test_unseen') if i.verb == 'push'))")
rm -rf outputs/wm_push/$name; mkdir -p outputs/wm_push
taskset -c $core .venv/bin/lerobot-eval --policy.path=$ckpt --policy.device=cpu --env.type=robodreamer_tabletop \
  --env.task="$PUSHES" --eval.n_episodes=3 --eval.batch_size=1 --eval.use_async_envs=false --seed=1000 \
  --env.reward_type=progress --policy.track_plan=true --policy.replan_every=32 --policy.plan_lookahead=7 \
  --output_dir=outputs/wm_push/$name "$@" > outputs/wm_push/$name.log 2>&1
grep -o "'pc_success': [0-9.]*" outputs/wm_push/$name.log | tail -1 | sed "s/^/$name /"
# The row this run adds to (or replaces in) the committed summary: outputs/ may not survive.
.venv/bin/python - "$name" "$ckpt" "$*" <<'PY'
import json, sys
from pathlib import Path
name, ckpt, flags = sys.argv[1:]
path = Path("benchmarks/results/wm_push/push_screen_summary.json")
summary = json.loads(path.read_text())
o = json.loads(Path(f"outputs/wm_push/{name}/eval_info.json").read_text())["overall"]
summary["rows"][name] = {"checkpoint": ckpt, "flags": flags, "successes": round(o["pc_success"] * o["n_episodes"] / 100),
                         "n": o["n_episodes"], "progress": round(o["avg_max_reward"], 3)}
path.write_text(json.dumps(summary, indent=2) + "\n")
PY
