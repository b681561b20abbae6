"""Shared fixtures of the tabletop tests: one session-wide batch of scripted-expert episodes."""

from __future__ import annotations

import pytest
from tabletop_helpers import EPISODES_PER_TEMPLATE, SAMPLE_SEED, by_template


@pytest.fixture(scope="session")
def expert_rollouts() -> list[dict]:
    """EPISODES_PER_TEMPLATE expert episodes per template (a different instruction each), 64 px frames."""
    from lerobot_robodreamer.envs.env import RoboDreamerTabletopEnv
    from lerobot_robodreamer.envs.expert import run_expert

    env = RoboDreamerTabletopEnv(image_size=64)
    out = []
    for key, instructions in by_template().items():
        for k in range(EPISODES_PER_TEMPLATE):
            ins = instructions[(7 * k) % len(instructions)]
            obs, _ = env.reset(seed=SAMPLE_SEED + k, options={"instruction": ins.text})
            success, steps = run_expert(env)
            out.append({"template": key, "instruction": ins, "success": success, "steps": steps,
                        "first": obs["pixels"], "last": env.render().copy(), "state": env.scene_state()})
    env.close()
    return out
