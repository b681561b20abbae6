"""benchmarks/recipes/gripper_prior.py: the verbs with one gripper command, read off real tabletop demonstrations and
normalised with a checkpoint's own action statistics, land in its config, which the policy then loads."""

import importlib.util
import json
import shutil
from pathlib import Path

import pytest

from lerobot_policy_robodreamer import RoboDreamerConfig
from lerobot_robodreamer.envs import make_demos

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "checkpoints" / "robodreamer_tabletop_cpu"


def load_script():
    spec = importlib.util.spec_from_file_location("gripper_prior", REPO / "benchmarks" / "recipes" / "gripper_prior.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_push_demonstrations_hold_the_gripper_closed_and_the_prior_reaches_the_config(tmp_path):
    tasks = "push red block near blue block,move red block near blue block"
    make_demos.main(["--split", tasks, "--episodes", "4", "--seed", "3", "--no-video", "--image-size", "32",
                     "--output", str(tmp_path / "demos")])
    checkpoint = tmp_path / "ckpt"
    checkpoint.mkdir()
    for f in SHIPPED.glob("policy_postprocessor*"):
        shutil.copy(f, checkpoint)
    config = json.loads((SHIPPED / "config.json").read_text())
    config.pop("held_gripper", None)  # the shipped checkpoint holds one already: start without
    (checkpoint / "config.json").write_text(json.dumps(config, indent=4))
    before = (checkpoint / "config.json").read_bytes()
    script = load_script()
    assert script.main([str(tmp_path / "demos"), str(checkpoint), "--min-steps", "10", "--dry-run"])  # prints, writes nothing
    assert (checkpoint / "config.json").read_bytes() == before
    written = script.main([str(tmp_path / "demos"), str(checkpoint), "--min-steps", "10"])[str(checkpoint)]
    mean, std = script.action_statistics(checkpoint)
    assert written == {"push": pytest.approx((1.0 - mean) / std)}  # closed (+1), in the policy's units; move opens
    config = RoboDreamerConfig.from_pretrained(checkpoint)
    assert config.held_gripper == written
    with pytest.raises(FileNotFoundError, match="LeRobotDataset"):
        script.main([str(tmp_path), str(checkpoint)])
