"""benchmarks/results/image_bc_budget/union.sh: Image-BC's equal-data run merges the four demonstration sets the
composed chain trained on, then hands the merge to run.sh; a missing set is named with the recipe that makes it, and
nothing is merged or trained (the merge and run.sh are stand-ins that log their calls)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
ROOTS = ["outputs/idm3/data", "outputs/detour/data", "outputs/pushdemos/data", "outputs/idm_recovery/recovery"]


def run_union(tmp_path: Path, roots: list[str]) -> tuple[subprocess.CompletedProcess, list[str]]:
    work, log = tmp_path / "work", tmp_path / "calls.log"
    script = work / "benchmarks" / "results" / "image_bc_budget" / "union.sh"
    script.parent.mkdir(parents=True)
    shutil.copy(REPO / "benchmarks" / "results" / "image_bc_budget" / "union.sh", script)
    (script.parent / "run.sh").write_text(f'echo "run.sh DATA=$DATA RESULTS=$RESULTS OUT=$OUT" >> {log}\n')
    (work / ".venv" / "bin").mkdir(parents=True)
    python = work / ".venv" / "bin" / "python"
    python.write_text(f'#!/bin/sh\necho "python $*" >> {log}\n')
    python.chmod(0o755)
    for root in roots:
        (work / root / "meta").mkdir(parents=True)
        (work / root / "meta" / "info.json").write_text("{}")
    done = subprocess.run(["bash", str(script)], cwd=tmp_path, env={"PATH": "/usr/bin:/bin"}, capture_output=True,
                          text=True, timeout=60)
    return done, log.read_text().splitlines() if log.exists() else []


def test_the_four_sets_are_merged_and_trained_on(tmp_path):
    done, calls = run_union(tmp_path, ROOTS)
    assert done.returncode == 0, done.stderr
    assert calls[0] == "python benchmarks/recipes/merge_demos.py outputs/image_bc_union/data " + " ".join(ROOTS)
    assert calls[1] == ("run.sh DATA=outputs/image_bc_union/data RESULTS=benchmarks/results/image_bc_budget/union "
                        "OUT=outputs/image_bc_union")


def test_a_missing_set_is_named_with_its_recipe_and_nothing_runs(tmp_path):
    done, calls = run_union(tmp_path, [r for r in ROOTS if "recovery" not in r])
    assert done.returncode == 2 and calls == []
    assert "outputs/idm_recovery/recovery: no LeRobotDataset there" in done.stderr
    assert "idm_policy_recovery_cpu.sh" in done.stderr


def test_train_0_evaluates_without_the_four_sets(tmp_path):
    """The second half of a split run, on a machine that lost outputs/: no merge, run.sh straight away."""
    work, log = tmp_path / "work", tmp_path / "calls.log"
    script = work / "benchmarks" / "results" / "image_bc_budget" / "union.sh"
    script.parent.mkdir(parents=True)
    shutil.copy(REPO / "benchmarks" / "results" / "image_bc_budget" / "union.sh", script)
    (script.parent / "run.sh").write_text(f'echo "run.sh TRAIN=$TRAIN DATA=$DATA" >> {log}\n')
    done = subprocess.run(["bash", str(script)], cwd=tmp_path, env={"PATH": "/usr/bin:/bin", "TRAIN": "0"},
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert log.read_text().splitlines() == ["run.sh TRAIN=0 DATA=outputs/image_bc_union/data"]


def run_budget(tmp_path: Path, env: dict[str, str]) -> tuple[subprocess.CompletedProcess, list[str], Path]:
    """run.sh with stand-ins for the recipes it calls: training writes a checkpoint, evaluation logs its argument."""
    work, log = tmp_path / "work", tmp_path / "calls.log"
    script = work / "benchmarks" / "results" / "image_bc_budget" / "run.sh"
    script.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(REPO / "benchmarks" / "results" / "image_bc_budget" / "run.sh", script)
    recipes = work / "benchmarks" / "recipes"
    recipes.mkdir(parents=True, exist_ok=True)
    (recipes / "demos_cpu.sh").write_text(f'echo "demos $1" >> {log}\n')
    (recipes / "image_bc_cpu.sh").write_text(
        f'echo "train $1" >> {log}\nmkdir -p "$1/train/checkpoints/000010/pretrained_model"\n'
        'echo "{}" > "$1/train/checkpoints/000010/pretrained_model/config.json"\n'
        'ln -sfn 000010 "$1/train/checkpoints/last"\necho "INFO step:10" > "$1/train.log"\n')
    (recipes / "full_eval_four_sets.sh").write_text(f'echo "eval $1 $2 $3" >> {log}\n')
    (work / ".venv" / "bin").mkdir(parents=True, exist_ok=True)
    python = work / ".venv" / "bin" / "python"
    python.write_text(f'#!/bin/sh\necho "python $*" >> {log}\n')
    python.chmod(0o755)
    done = subprocess.run(["bash", str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=60,
                          env={"PATH": "/usr/bin:/bin", "SEEDS": "0", "OUT": "outputs/bc", "RESULTS": "results", **env})
    return done, log.read_text().splitlines() if log.exists() else [], work


def test_a_run_split_over_two_machines_trains_keeps_then_evaluates_the_kept_copy(tmp_path):
    done, calls, work = run_budget(tmp_path, {"EVAL": "0", "KEEP": "1"})
    assert done.returncode == 0, done.stderr
    assert [c.split()[0] for c in calls] == ["demos", "train", "python"]  # no evaluation
    assert (work / "results" / "seed0" / "checkpoint" / "config.json").is_file()
    assert (work / "results" / "seed0" / "image_bc_training_log.txt").read_text().endswith("INFO step:10\n")
    shutil.rmtree(work / "outputs")  # the next machine has no outputs/
    (tmp_path / "calls.log").unlink()
    done, calls, work = run_budget(tmp_path, {"TRAIN": "0"})
    assert done.returncode == 0, done.stderr
    assert calls == ["eval results/seed0/checkpoint image_bc_tabletop_cpu results/seed0"]


def test_train_0_with_nothing_to_evaluate_names_both_places(tmp_path):
    done, calls, _ = run_budget(tmp_path, {"TRAIN": "0"})
    assert done.returncode != 0 and calls == []
    log = (tmp_path / "work" / "outputs" / "bc_s0.log").read_text()
    assert "outputs/bc_s0/train/checkpoints/last/pretrained_model or results/seed0/checkpoint" in log
