#!/usr/bin/env bash
# The full lerobot-eval of a tabletop checkpoint (issue 19): every instruction of test_unseen and test_seen, EPISODES
# episodes each (seeds from 1000, or SEED), the same command for every policy type, then one summary with 95 % Wilson
# intervals in benchmarks/results/full_eval_NAME.json (the eval folders stay under outputs/full_eval/NAME_SET).
# Usage: bash benchmarks/recipes/full_eval_cpu.sh CHECKPOINT NAME [EPISODES=3] [FLAGS...]
#   FLAGS: more lerobot-eval flags, e.g. --policy.replan_every=8 (a sweep); RESULTS: the report's folder (default
#   benchmarks/results, whose full_eval_*.json are the README table's rows); SETS: the sets (default
#   "test_unseen test_seen"; a screen may take test_unseen alone); SEED: the first episode seed (default 1000; another
#   one is a second evaluation of the same checkpoint, on other episodes); BIN (default .venv/bin); DEVICE (default
#   cpu: the policy's device); MAX_TASKS (the first N instructions of each set only: a smoke test, not a result);
#   EVAL_DIR (default outputs/full_eval): the eval folders' parent. Two runs of one NAME at once (two training seeds
#   named as the shipped checkpoint, into other RESULTS) need their own EVAL_DIR, or they share one folder.
set -euo pipefail
cd "$(dirname "$0")/../.."
CKPT=${1:?usage: full_eval_cpu.sh CHECKPOINT NAME [EPISODES]}
NAME=${2:?usage: full_eval_cpu.sh CHECKPOINT NAME [EPISODES]}
EPISODES=${3:-3}
RESULTS=${RESULTS:-benchmarks/results}
SETS=${SETS:-test_unseen test_seen}
SEED=${SEED:-1000}
BIN=${BIN:-.venv/bin}
DEVICE=${DEVICE:-cpu}
export MUJOCO_GL=${MUJOCO_GL:-egl} HF_HUB_OFFLINE=1 OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
EVAL_DIR=${EVAL_DIR:-outputs/full_eval}
mkdir -p "$EVAL_DIR"
for SET in $SETS; do
  TASKS=$($BIN/python -c "from lerobot_robodreamer.envs.split import load_split; print(','.join(load_split()['$SET'][:${MAX_TASKS:-None}]))")
  rm -rf "$EVAL_DIR/${NAME}_$SET"
  $BIN/lerobot-eval --policy.path="$CKPT" --policy.device="$DEVICE" --env.type=robodreamer_tabletop --env.task="$TASKS" \
    --eval.n_episodes="$EPISODES" --eval.batch_size=1 --eval.use_async_envs=false --seed="$SEED" \
    --env.reward_type=progress --output_dir="$EVAL_DIR/${NAME}_$SET" "${@:4}" > "$EVAL_DIR/${NAME}_$SET.log" 2>&1
done
EVAL_DIR="$EVAL_DIR" DEVICE="$DEVICE" MAX_TASKS="${MAX_TASKS:-}" $BIN/python - "$CKPT" "$NAME" "$EPISODES" "$RESULTS" "$SETS" "$SEED" "${@:4}" <<'PY'
import importlib.util, json, os, sys
from pathlib import Path
ckpt, name, episodes, results_dir, sets, seed, flags = (sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4],
                                                        sys.argv[5].split(), int(sys.argv[6]), sys.argv[7:])
spec = importlib.util.spec_from_file_location("tabletop_results", "benchmarks/tabletop_results.py")
results = importlib.util.module_from_spec(spec)
spec.loader.exec_module(results)
from lerobot_robodreamer.envs.lerobot_config import RoboDreamerTabletopEnvConfig
env = [f"RESULTS={results_dir}"] if results_dir != "benchmarks/results" else []
env += [f"SETS='{' '.join(sets)}'"] if sets != ["test_unseen", "test_seen"] else []
env += [f"SEED={seed}"] if seed != 1000 else []
env += [f"{k}={os.environ[k]}" for k in ("DEVICE", "MAX_TASKS") if os.environ[k] not in ("", "cpu")]
report = {"command": " ".join([*env,
                                "bash benchmarks/recipes/full_eval_cpu.sh", ckpt, name, str(episodes), *flags]), "checkpoint": ckpt,
          "episodes_per_instruction": episodes, "seed": seed,
          "grasp_rule": next((f.split("=", 1)[1] for f in flags if f.startswith("--env.grasp_rule=")),
                             RoboDreamerTabletopEnvConfig.grasp_rule)}  # the env's (full_eval_pooled.py pools one rule)
for split in sets:
    info = json.loads(Path(os.environ["EVAL_DIR"], f"{name}_{split}", "eval_info.json").read_text())
    per_task = {t["task_group"]: t["metrics"] for t in info["per_task"]}  # one task group per instruction
    successes = sum(sum(map(bool, m["successes"])) for m in per_task.values())
    n = sum(len(m["successes"]) for m in per_task.values())
    report[split] = {"success": results.rate(successes, n), "progress": info["overall"]["avg_max_reward"],
                     "eval_ep_s": info["overall"]["eval_ep_s"], "instructions": len(per_task),
                     "succeeded": {t: sum(map(bool, m["successes"])) for t, m in per_task.items() if any(m["successes"])}}
    print(name, split, f"{successes}/{n}", f"progress {report[split]['progress']:.3f}", report[split]["succeeded"])
out = Path(results_dir) / f"full_eval_{name}.json"
out.parent.mkdir(parents=True, exist_ok=True)
out.write_text(json.dumps(report, indent=2) + "\n")
PY
