"""benchmarks/recipes/stall_replan.py: the stall re-plan read off real tabletop demonstrations, in a checkpoint's own
normalised units, lands in its config, which the policy then loads."""

import importlib.util
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from lerobot_policy_robodreamer import RoboDreamerConfig
from lerobot_robodreamer.envs import make_demos
from lerobot_robodreamer.stall import stall_windows

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "checkpoints" / "robodreamer_tabletop_cpu"


def load_script():
    spec = importlib.util.spec_from_file_location("stall_replan", REPO / "benchmarks" / "recipes" / "stall_replan.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_demonstrations_give_a_stall_distance_below_every_closed_window_and_it_reaches_the_config(tmp_path):
    make_demos.main(["--split", "move red block near blue block,put red block on blue block", "--episodes", "4",
                     "--seed", "3", "--no-video", "--image-size", "32", "--output", str(tmp_path / "demos")])
    checkpoint = tmp_path / "ckpt"
    checkpoint.mkdir()
    for f in [*SHIPPED.glob("policy_postprocessor*"), *SHIPPED.glob("policy_preprocessor*")]:
        shutil.copy(f, checkpoint)
    config = {k: v for k, v in json.loads((SHIPPED / "config.json").read_text()).items() if not k.startswith("stall_")}
    (checkpoint / "config.json").write_text(json.dumps(config, indent=4))
    before = (checkpoint / "config.json").read_bytes()
    script = load_script()
    assert script.main([str(tmp_path / "demos"), str(checkpoint), "--steps", "4", "--dry-run"])
    assert (checkpoint / "config.json").read_bytes() == before  # a dry run writes nothing
    written = script.main([str(tmp_path / "demos"), str(checkpoint), "--steps", "4"])[str(checkpoint)]
    s_mean, s_std = script.normaliser_statistics(checkpoint, "preprocessor", "observation.state")
    a_mean, a_std = script.normaliser_statistics(checkpoint, "postprocessor", "action")
    assert written["stall_gripper_closed_above"] == pytest.approx((0.0 - a_mean[-1]) / a_std[-1])  # between -1 and +1
    # no demonstration moves less over 4 closed steps, and one moves exactly that little
    episodes = script.dataset_episodes(tmp_path / "demos")
    windows = np.concatenate([stall_windows((s - s_mean) / s_std, a[:, -1] > 0, 4) for s, a in episodes])
    assert written["stall_replan_distance"] == pytest.approx(windows.min()) and windows.min() > 0
    config = RoboDreamerConfig.from_pretrained(checkpoint)
    assert (config.stall_replan_steps, config.stall_replan_distance) == (4, written["stall_replan_distance"])
    with pytest.raises(FileNotFoundError, match="LeRobotDataset"):
        script.main([str(tmp_path), str(checkpoint)])
