"""benchmarks/recipes/world_model_cpu.sh: STOP_AFTER ends lerobot-train after a saved checkpoint, keeping its schedule.

A stand-in lerobot-train (BIN) saves a checkpoint every step the way LeRobot does (the step's folder, then `last`
pointed at it), so the recipe's own shell runs as in a real stage, without training anything.
"""

import os
import subprocess
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

FAKE_TRAIN = """#!/usr/bin/env bash
for a in "$@"; do case $a in --output_dir=*) out=${a#*=};; --steps=*) steps=${a#*=};; esac; done
echo "schedule over $steps steps" >> "$out.args"
for ((step = 1; step <= steps; step++)); do
  sleep 0.5
  name=$(printf '%06d' $step)
  mkdir -p "$out/checkpoints/$name/pretrained_model"
  ln -sfn "$name" "$out/checkpoints/last"
done
"""


def run_recipe(tmp_path: Path, steps: int, stop_after: str | None) -> tuple[subprocess.CompletedProcess, Path, float]:
    bin_dir, data, ae, start = (tmp_path / d for d in ("bin", "data", "ae", "from"))
    for d in (bin_dir, data / "meta", ae, start):
        d.mkdir(parents=True)
    (data / "meta" / "info.json").write_text("{}")  # demos_cpu.sh: the demonstrations are there
    (ae / "latent_stats.json").write_text("{}")  # the autoencoder is there
    train = bin_dir / "lerobot-train"
    train.write_text(FAKE_TRAIN)
    train.chmod(0o755)
    env = {**os.environ, "BIN": str(bin_dir), "DATA": str(data), "AE": str(ae), "FROM": str(start)}
    env.pop("STOP_AFTER", None)
    if stop_after is not None:
        env["STOP_AFTER"] = stop_after
    out = tmp_path / "stage"
    began = time.monotonic()
    done = subprocess.run(["bash", str(REPO / "benchmarks/recipes/world_model_cpu.sh"), str(out), str(steps), "monolithic"],
                          env=env, capture_output=True, text=True, timeout=120)
    return done, out, time.monotonic() - began


def test_stop_after_ends_training_once_that_checkpoint_is_saved_and_the_schedule_still_spans_all_steps(tmp_path):
    done, out, seconds = run_recipe(tmp_path, steps=400, stop_after="2")
    assert done.returncode == 0, done.stderr
    checkpoints = sorted(p.name for p in (out / "train" / "checkpoints").iterdir())
    assert "000002" in checkpoints
    assert "000400" not in checkpoints and seconds < 60  # stopped long before the 400 steps' 200 s
    assert "schedule over 400 steps" in (out / "train.args").read_text()
    assert "STOP_AFTER=2: checkpoint 0000" in (out / "train.log").read_text()


def test_without_stop_after_training_runs_every_step(tmp_path):
    done, out, _ = run_recipe(tmp_path, steps=3, stop_after=None)
    assert done.returncode == 0, done.stderr
    assert os.readlink(out / "train" / "checkpoints" / "last") == "000003"
    assert "STOP_AFTER" not in (out / "train.log").read_text()
