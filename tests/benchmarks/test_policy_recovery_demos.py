"""benchmarks/recipes/policy_recovery_demos.py: the checkpoint's own loop leads in, unrecorded, and the expert's
finish from there is a demonstration in make_demos' schema."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.constants import OBS_STATE
from safetensors.numpy import load_file

from lerobot_robodreamer.dataset_meta import read_components_file
from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv
from lerobot_robodreamer.envs.make_demos import episode_instruction, episode_seed
from lerobot_robodreamer.envs.split import resolve_task

REPO = Path(__file__).resolve().parents[2]
CHECKPOINT = REPO / "checkpoints" / "robodreamer_tabletop_cpu"


def load_script():
    spec = importlib.util.spec_from_file_location("policy_recovery_demos",
                                                  REPO / "benchmarks" / "recipes" / "policy_recovery_demos.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_episodes_start_where_the_loop_left_the_scene_and_end_solved(tmp_path):
    out = load_script().main(["--checkpoint", str(CHECKPOINT), "--plans", "oracle", "--episodes", "2", "--seed", "3",
                              "--max-lead-in", "6", "--output", str(tmp_path / "demos")])
    data = LeRobotDataset("local/robodreamer_tabletop_policy_recovery", root=out)
    record = json.loads((out / "meta" / "robodreamer_demos.json").read_text())
    kept = [r for r in record["records"] if r["expert_succeeded"]]
    assert data.num_episodes == 2 and len(kept) == 2
    texts = [episode_instruction([i.text for i in resolve_task("train")], k, 3) for k in range(2)]
    assert [r["instruction"] for r in kept] == texts
    assert set(read_components_file(out)) == set(texts)
    states = np.asarray(data.hf_dataset.with_format("numpy")[OBS_STATE])
    starts = np.asarray(data.meta.episodes["dataset_from_index"])
    env = RoboDreamerTabletopEnv(task="train", image_size=64)
    for r, start in zip(kept, starts, strict=True):
        reset_state = env.reset(seed=episode_seed(r["episode"], r["attempt"], 3), options={"instruction": r["instruction"]})[0]["agent_pos"]
        moved = not np.allclose(states[start], reset_state, atol=1e-4)
        assert moved == (r["lead_in"] > 0)  # a lead-in moves the gripper before the recording starts
    env.close()
    # normalised in the checkpoint's units, so an IDM stage from it and swap_inverse_dynamics.py agree
    saved = load_file(next(CHECKPOINT.glob("policy_preprocessor_step_*_normalizer_processor.safetensors")))
    stats = json.loads((out / "meta" / "stats.json").read_text())
    np.testing.assert_allclose(stats["action"]["mean"], saved["action.mean"])
    np.testing.assert_allclose(stats["observation.state"]["std"], saved["observation.state.std"])
    own = json.loads((out / "meta" / "robodreamer_own_stats.json").read_text())
    assert not np.allclose(own["action"]["mean"], saved["action.mean"])
    with pytest.raises(SystemExit, match="exists"):
        load_script().main(["--checkpoint", str(CHECKPOINT), "--episodes", "1", "--seed", "3", "--output", str(out)])
