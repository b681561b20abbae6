"""benchmarks/recipes/goal_rows_shipped_loop.sh: the goal checkpoint with the shipped decoder, verifier and loop."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
RECIPE = REPO / "benchmarks" / "recipes" / "goal_rows_shipped_loop.sh"
SHIPPED = REPO / "checkpoints" / "robodreamer_tabletop_cpu"
GOAL = REPO / "checkpoints" / "robodreamer_goal_tabletop_cpu"


def run_recipe(out: Path, rows: str, build: str = "1", **extra: str) -> subprocess.CompletedProcess:
    env = os.environ | {"ROWS": rows, "BUILD": build, "BIN": str(Path(sys.executable).parent), "HF_HUB_OFFLINE": "1"} | extra
    return subprocess.run(["bash", str(RECIPE), str(out)], env=env, capture_output=True, text=True, timeout=600)


def test_the_goal_checkpoint_gets_the_shipped_decoder_verifier_and_loop_and_keeps_its_world_model(tmp_path):
    from safetensors.torch import load_file

    from lerobot_policy_robodreamer import RoboDreamerPolicy

    done = run_recipe(tmp_path, " ")  # build only: no row evaluated
    assert done.returncode == 0, done.stderr
    built = tmp_path / "robodreamer_goal_shipped_loop"
    tensors, shipped, goal = (load_file(p / "model.safetensors") for p in (built, SHIPPED, GOAL))
    for prefix, source in (("planner.inverse_dynamics.", shipped), ("planner.verifier.", shipped),
                           ("planner.world_model.", goal)):
        keys = [k for k in source if k.startswith(prefix)]
        assert keys and all(tensors[k].equal(source[k]) for k in keys), prefix
    config, source = (json.loads((p / "config.json").read_text()) for p in (built, SHIPPED))
    assert config["plan_select"] == "verifier" and config["plan_samples"] == source["plan_samples"] > 1
    assert config["held_gripper"] == source["held_gripper"] and config["num_inference_steps"] == source["num_inference_steps"]
    assert config["goal_modalities"] == ["goal_image", "goal_sketch"]  # the goal world model's own conditions stay
    policy = RoboDreamerPolicy.from_pretrained(built)
    assert policy.planner.verifier is not None
    committed = json.loads((GOAL / "config.json").read_text())  # the copy changed, the committed checkpoint did not
    assert committed.get("plan_select", "medoid") != "verifier" and committed["plan_samples"] == 1


def test_goal_names_another_training_seed_of_the_goal_checkpoint(tmp_path):
    import shutil

    from safetensors.torch import load_file, save_file

    other = tmp_path / "goal_seed1"  # stands in for another seed: one world-model tensor changed
    shutil.copytree(GOAL, other)
    tensors = load_file(other / "model.safetensors")
    key = next(k for k in tensors if k.startswith("planner.world_model.denoiser."))
    tensors[key] = tensors[key] + 1.0
    save_file(tensors, other / "model.safetensors", metadata={"format": "pt"})
    done = run_recipe(tmp_path / "out", " ", GOAL=str(other))
    assert done.returncode == 0, done.stderr
    built = load_file(tmp_path / "out" / "robodreamer_goal_shipped_loop" / "model.safetensors")
    assert built[key].equal(tensors[key]) and not built[key].equal(load_file(GOAL / "model.safetensors")[key])


def test_an_unknown_row_is_refused_by_name(tmp_path):
    done = run_recipe(tmp_path, "goal_video", build="0")
    assert done.returncode == 2 and "goal_video" in done.stderr and "goal_image" in done.stderr

