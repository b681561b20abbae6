"""The checkpoint shipped in the repository: loads with --policy.path semantics, acts, and carries its evidence."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import torch

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "checkpoints" / "robodreamer_tabletop_cpu"
GOAL = REPO / "checkpoints" / "robodreamer_goal_tabletop_cpu"  # the goal rows: trained with goal image and sketch too
ALL_SHIPPED = [SHIPPED, REPO / "checkpoints" / "monolithic_tabletop_cpu", GOAL]  # the composed model and its baseline
IMAGE_BC = REPO / "checkpoints" / "image_bc_tabletop_cpu"  # the paper's Image-BC row, at an equal wall-clock budget


@pytest.mark.parametrize("ckpt", [*ALL_SHIPPED, IMAGE_BC], ids=lambda p: p.name)
def test_the_shipped_checkpoint_is_small_and_complete(ckpt):
    files = {p.name for p in ckpt.iterdir()}
    assert {"config.json", "model.safetensors", "train_config.json", "training_log.txt", "eval_info.json"} <= files
    assert any(name.startswith("policy_preprocessor") for name in files)
    assert (ckpt / "model.safetensors").stat().st_size < 24 * 2**20  # small enough for a git repository (20.1 MiB with the plan verifier)
    assert "End of training" in (ckpt / "training_log.txt").read_text() or "step:" in (ckpt / "training_log.txt").read_text()
    config = json.loads((ckpt / "config.json").read_text())
    assert config["pretrained_path"] is None and config.get("autoencoder_path") is None  # stands alone
    info = json.loads((ckpt / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] > 0 and 0 <= info["overall"]["pc_success"] <= 100


def test_the_readme_quotes_the_shipped_eval_info():
    """The README's quick-start numbers come from the shipped eval_info.json, not from memory."""
    info = json.loads((SHIPPED / "eval_info.json").read_text())
    readme = (REPO / "README.md").read_text()
    n = info["overall"]["n_episodes"]
    assert re.search(rf"{info['overall']['pc_success']:.1f}% of {n} episodes", readme), "README must quote eval_info.json"


@pytest.mark.parametrize("ckpt", ALL_SHIPPED, ids=lambda p: p.name)
def test_the_shipped_checkpoint_loads_strictly_and_plans_on_the_tabletop(ckpt):
    import lerobot_policy_robodreamer  # noqa: F401
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_policy_robodreamer import RoboDreamerPolicy
    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv

    policy = RoboDreamerPolicy.from_pretrained(ckpt, strict=True).eval()
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(ckpt))
    cfg = policy.config
    env = RoboDreamerTabletopEnv(task="move red block near yellow block", image_size=cfg.image_features[cfg.camera_key].shape[-1])
    obs, _ = env.reset(seed=0)
    batch = {cfg.camera_key: torch.from_numpy(obs["pixels"]).permute(2, 0, 1).float() / 255,
             "observation.state": torch.from_numpy(obs["agent_pos"]), "task": "move red block near yellow block"}
    actions = []
    for _ in range(2):  # same seed, same plan: the checkpoint is deterministic given the noise
        policy.reset()
        actions.append(post(policy.select_action(pre(dict(batch)), generator=torch.Generator().manual_seed(0))))
    assert actions[0].shape == (1, env.action_space.shape[0])
    assert torch.isfinite(actions[0]).all() and torch.equal(actions[0], actions[1])
    obs, *_ = env.step(np.clip(actions[0][0].numpy(), -1, 1))
    env.close()


def test_the_goal_checkpoints_plan_follows_the_goal_image_it_is_given():
    """The goal rows' checkpoint composes a goal image from the env (`--env.goal_image=true`) with the language."""
    import lerobot_policy_robodreamer  # noqa: F401
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_policy_robodreamer import RoboDreamerPolicy
    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv

    policy = RoboDreamerPolicy.from_pretrained(GOAL, strict=True).eval()
    assert set(policy.config.goal_modalities) == {"goal_image", "goal_sketch"} and policy.config.goal_image_channels
    pre, _ = make_pre_post_processors(policy.config, pretrained_path=str(GOAL))
    cfg = policy.config
    cfg.save_predicted_video, cfg.plan_with = True, ("language", "goal_image")
    text = "move red block near yellow block"
    env = RoboDreamerTabletopEnv(task=text, image_size=cfg.image_features[cfg.camera_key].shape[-1])
    obs, _ = env.reset(seed=0)
    goal = env.render_goal()
    env.close()
    plans = []
    for image in (goal, obs["pixels"]):  # the episode's goal, then a "goal" that is the current frame
        batch = {cfg.camera_key: torch.from_numpy(obs["pixels"]).permute(2, 0, 1).float() / 255,
                 "observation.state": torch.from_numpy(obs["agent_pos"]), "task": text,
                 "observation.images.goal_image": torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1).float() / 255}
        policy.reset()
        policy.select_action(pre(batch), generator=torch.Generator().manual_seed(0))
        plans.append(policy.last_predicted_latents.clone())
    assert not torch.allclose(plans[0], plans[1], atol=1e-3)  # the same noise: only the goal image differs


def test_the_shipped_image_bc_checkpoint_loads_strictly_and_acts_on_the_tabletop():
    import lerobot_policy_robodreamer  # noqa: F401
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_policy_robodreamer import ImageBCPolicy
    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv

    policy = ImageBCPolicy.from_pretrained(IMAGE_BC, strict=True).eval()
    assert policy.config.type == "robodreamer_image_bc"
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(IMAGE_BC))
    text = "move red block near yellow block"
    env = RoboDreamerTabletopEnv(task=text, image_size=policy.config.image_features[policy.config.camera_key].shape[-1])
    obs, _ = env.reset(seed=0)
    batch = {policy.config.camera_key: torch.from_numpy(obs["pixels"]).permute(2, 0, 1).float() / 255,
             "observation.state": torch.from_numpy(obs["agent_pos"]), "task": text}
    policy.reset()
    action = post(policy.select_action(pre(dict(batch))))
    assert action.shape == (1, env.action_space.shape[0]) and torch.isfinite(action).all()
    env.step(np.clip(action[0].numpy(), -1, 1))
    env.close()
