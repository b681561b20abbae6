"""benchmarks/recipes/image_bc_cpu_ship.sh ships a kept results folder (run.sh KEEP=1: checkpoint/ and its training
log, committed) as checkpoints/NAME, evaluating it outside the committed folder; a folder without the log is refused
before anything is copied. lerobot-eval is a stand-in that writes an eval_info.json naming its output folder."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
FAKE_EVAL = '''#!/bin/sh
for a in "$@"; do case $a in --output_dir=*) out=${a#--output_dir=};; esac; done
mkdir -p "$out" && echo "{\\"output_dir\\": \\"$PWD/$out\\"}" > "$out/eval_info.json"
'''


def make_work(tmp_path: Path, with_log: bool = True) -> Path:
    work = tmp_path / "work"
    for rel in ("benchmarks/recipes/image_bc_cpu_ship.sh", "benchmarks/tabletop_results.py", "benchmarks/recipes/cpu.json"):
        (work / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(REPO / rel, work / rel)
    bin_dir = work / ".venv" / "bin"
    bin_dir.mkdir(parents=True)
    (bin_dir / "python").write_text(f'#!/bin/sh\nexec "{sys.executable}" "$@"\n')
    (bin_dir / "lerobot-eval").write_text(FAKE_EVAL)
    for f in bin_dir.iterdir():
        f.chmod(0o755)
    kept = work / "results" / "seed0"
    (kept / "checkpoint").mkdir(parents=True)
    (kept / "checkpoint" / "config.json").write_text(json.dumps({"type": "robodreamer_image_bc", "pretrained_path": "x"}))
    (kept / "checkpoint" / "train_config.json").write_text(json.dumps({"dataset": {"root": f"{work}/outputs/d"}}))
    (kept / "checkpoint" / "model.safetensors").write_bytes(b"weights")
    if with_log:
        (kept / "image_bc_training_log.txt").write_text("# Image-BC, training seed 0: run.sh\nINFO step:38K\n")
    return work


def test_a_kept_results_folder_ships_with_its_log_and_is_evaluated_outside_it(tmp_path):
    work = make_work(tmp_path)
    done = subprocess.run(["bash", "benchmarks/recipes/image_bc_cpu_ship.sh", "results/seed0"], cwd=work,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    dest = work / "checkpoints" / "image_bc_tabletop_cpu"
    assert (dest / "model.safetensors").read_bytes() == b"weights"
    assert (dest / "training_log.txt").read_text().startswith("# Image-BC, training seed 0: run.sh")
    assert json.loads((dest / "config.json").read_text())["pretrained_path"] is None
    assert json.loads((dest / "train_config.json").read_text())["dataset"]["root"] == "outputs/d"  # no machine path
    assert json.loads((dest / "eval_info.json").read_text())["output_dir"] == "outputs/image_bc_tabletop_cpu_ship_eval"
    assert sorted(p.name for p in (work / "results" / "seed0").iterdir()) == ["checkpoint", "image_bc_training_log.txt"]


def test_a_kept_folder_without_its_training_log_is_refused_before_anything_is_copied(tmp_path):
    work = make_work(tmp_path, with_log=False)
    done = subprocess.run(["bash", "benchmarks/recipes/image_bc_cpu_ship.sh", "results/seed0"], cwd=work,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert "image_bc_training_log.txt" in done.stderr
    assert not (work / "checkpoints").exists()
