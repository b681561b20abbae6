"""benchmarks/recipes/loop_dagger_demos.py: the shipped loop's own episodes, with what its inverse dynamics reads at
every step (the real frame and the followed plan's frame) and the scripted expert's action there as the label."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.constants import ACTION, OBS_STATE
from safetensors.numpy import load_file

from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv
from lerobot_robodreamer.envs.make_demos import episode_seed

REPO = Path(__file__).resolve().parents[2]
CHECKPOINT = REPO / "checkpoints" / "robodreamer_tabletop_cpu"


def load_script():
    spec = importlib.util.spec_from_file_location("loop_dagger_demos",
                                                  REPO / "benchmarks" / "recipes" / "loop_dagger_demos.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_expert_labels_the_loops_states_beside_the_plan_frame_it_reads(tmp_path):
    script = load_script()
    # every chunk executed by the expert: the recording is then an expert rollout, which replays step for step
    out = script.main(["--checkpoint", str(CHECKPOINT), "--episodes", "2", "--seed", "5", "--oracle-fraction", "1",
                       "--expert-fraction", "1", "--output", str(tmp_path / "expert")])
    data = LeRobotDataset("local/robodreamer_tabletop_loop_dagger", root=out)
    rows = data.hf_dataset.with_format("numpy")
    record = json.loads((out / "meta" / "robodreamer_demos.json").read_text())
    assert data.num_episodes == 2 and all(r["succeeded_at"] > 0 and r["oracle_plans"] for r in record["records"])
    assert data.meta.features[script.PLAN_TARGET]["shape"] == (32, 32, 3)
    gaps = np.asarray(rows[f"{script.PLAN_TARGET}_gap"]).reshape(-1)
    starts = np.asarray(data.meta.episodes["dataset_from_index"])
    # a plan every 32 steps, its last frame read: 8 frames ahead for 4 steps, then 7, ... 1, then a new plan
    first = gaps[starts[0]: starts[0] + record["records"][0]["frames"]]
    assert first[:8].tolist() == [8, 8, 8, 8, 7, 7, 7, 7] and set(first.tolist()) <= set(range(1, 9))
    # the expert's look-ahead ends in the instructed relation: the detector passes its plans (one verdict per plan)
    aligned = np.asarray(rows[f"{script.PLAN_TARGET}_aligned"]).reshape(-1)
    assert set(aligned.tolist()) <= {0.0, 1.0} and aligned[starts[0]] == 1.0
    env = RoboDreamerTabletopEnv(task="train", image_size=64)
    for r, start in zip(record["records"], starts, strict=True):
        obs = env.reset(seed=episode_seed(r["episode"], 0, 5), options={"instruction": r["instruction"]})[0]
        for t in range(r["frames"] - 1):
            np.testing.assert_allclose(rows[OBS_STATE][start + t], obs["agent_pos"], atol=1e-5)
            obs = env.step(rows[ACTION][start + t])[0]
    env.close()
    saved = load_file(next(CHECKPOINT.glob("policy_preprocessor_step_*_normalizer_processor.safetensors")))
    stats = json.loads((out / "meta" / "stats.json").read_text())
    np.testing.assert_allclose(stats["action"]["mean"], saved["action.mean"])
    # the loop's own actions: the labels are the expert's at the states the loop reached, not what was executed
    loop = script.main(["--checkpoint", str(CHECKPOINT), "--episodes", "1", "--seed", "6", "--oracle-fraction", "0",
                        "--expert-fraction", "0", "--output", str(tmp_path / "loop")])
    rows = LeRobotDataset("local/robodreamer_tabletop_loop_dagger", root=loop).hf_dataset.with_format("numpy")
    env = RoboDreamerTabletopEnv(task="train", image_size=64)
    text = json.loads((loop / "meta" / "robodreamer_demos.json").read_text())["records"][0]["instruction"]
    env.reset(seed=episode_seed(0, 0, 6), options={"instruction": text})
    replayed = [env.step(a)[0]["agent_pos"] for a in rows[ACTION][:-1]]
    env.close()
    assert not np.allclose(np.stack(replayed), rows[OBS_STATE][1:], atol=1e-3)
    with pytest.raises(SystemExit, match="exists"):
        script.main(["--checkpoint", str(CHECKPOINT), "--episodes", "1", "--seed", "3", "--output", str(loop)])
    with pytest.raises(SystemExit, match="fractions"):
        script.main(["--checkpoint", str(CHECKPOINT), "--episodes", "1", "--seed", "3", "--expert-fraction", "2",
                     "--output", str(tmp_path / "bad")])
