#!/usr/bin/env bash
# Real-time control of the shipped checkpoint (issue 19): lerobot-eval at batch 1, 4 episodes of one unseen
# instruction (80 steps each unless solved), on the 2 cores; eval_ep_s is the seconds per episode.
# Usage: bash benchmarks/recipes/realtime_cpu.sh [CHECKPOINT=checkpoints/robodreamer_tabletop_cpu] [THREADS=2]
set -euo pipefail
cd "$(dirname "$0")/../.."
CKPT=${1:-checkpoints/robodreamer_tabletop_cpu}
export OMP_NUM_THREADS=${2:-2} MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1
OUT=outputs/realtime_$(basename "$CKPT")_t$OMP_NUM_THREADS
rm -rf "$OUT"
.venv/bin/lerobot-eval --policy.path="$CKPT" --policy.device=cpu --env.type=robodreamer_tabletop \
  --env.task="move green block behind red block" --eval.n_episodes=4 --eval.batch_size=1 --eval.use_async_envs=false \
  --output_dir="$OUT" --seed=1000 > "$OUT.log" 2>&1
.venv/bin/python - "$OUT/eval_info.json" "$CKPT" "$OMP_NUM_THREADS" <<'PY'
import json, subprocess, sys
info = json.load(open(sys.argv[1]))["overall"]
cpu = next((l.split(":", 1)[1].strip() for l in subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines()
            if l.startswith("Model name")), "")
record = {"checkpoint": sys.argv[2], "threads": int(sys.argv[3]), "cpu": cpu, "batch_size": 1,
          **{k: info[k] for k in ("n_episodes", "pc_success", "eval_s", "eval_ep_s")},
          "command": "bash benchmarks/recipes/realtime_cpu.sh " + " ".join(sys.argv[2:4])}
out = f"benchmarks/results/realtime_{sys.argv[2].rstrip('/').split('/')[-1]}_t{sys.argv[3]}.json"
open(out, "w").write(json.dumps(record, indent=2) + "\n")
print(out, record["eval_ep_s"])
PY
