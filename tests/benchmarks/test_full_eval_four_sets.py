"""benchmarks/recipes/full_eval_four_sets.sh: the four lerobot-eval sets land where full_eval_pooled.py reads them, each
at its own seed, with the layout flag on its set alone. lerobot-eval is a stand-in that records how it was called."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from bench_scripts import load_benchmark

REPO = Path(__file__).resolve().parents[2]
FAKE_EVAL = '''#!/usr/bin/env python3
import json, sys
from pathlib import Path
args = dict(a[2:].split("=", 1) for a in sys.argv[1:] if a.startswith("--") and "=" in a)
tasks = args["env.task"].split(",")
won = int(args["seed"]) // 1000 + ("env.layout_seed" in args)  # 1, 2, 3 and 2 successes: each set tells itself apart
out = Path(args["output_dir"])
out.mkdir(parents=True, exist_ok=True)
per_task = [{"task_group": t, "metrics": {"successes": [i < won for i in range(3)]}} for t in tasks]
info = {"per_task": per_task, "overall": {"avg_max_reward": 0.5, "eval_ep_s": 1.0}, "argv": sys.argv[1:]}
(out / "eval_info.json").write_text(json.dumps(info))
'''


def test_the_four_sets_are_the_ones_full_eval_pooled_reads(tmp_path):
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "python").write_text(f'#!/bin/sh\nexec "{sys.executable}" "$@"\n')
    (bin_dir / "lerobot-eval").write_text(FAKE_EVAL.replace("/usr/bin/env python3", sys.executable))
    for f in bin_dir.iterdir():
        f.chmod(0o755)
    env = os.environ | {"BIN": str(bin_dir), "MAX_TASKS": "1", "EVAL_DIR": str(tmp_path / "eval")}
    done = subprocess.run(["bash", str(REPO / "benchmarks/recipes/full_eval_four_sets.sh"), "some/checkpoint", "ck",
                           str(tmp_path / "r"), "--policy.plan_samples=4"], env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr
    pooled = load_benchmark("full_eval_pooled").pooled("ck", [tmp_path / "r"])
    assert pooled["test_unseen"]["sets"] == {"1000": (1, 3), "2000": (2, 3), "3000": (3, 3), "1000 own layouts": (2, 3)}
    for eval_info in (tmp_path / "eval").glob("*/eval_info.json"):
        argv = json.loads(eval_info.read_text())["argv"]
        assert "--policy.plan_samples=4" in argv and "--policy.path=some/checkpoint" in argv
        assert ("--env.layout_seed=instruction" in argv) == ("_layouts_" in eval_info.parent.name)
