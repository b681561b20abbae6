"""The MuJoCo tabletop benchmark for compositional instructions (see docs/tabletop.md).

Import-light on purpose: importing this package (which the policy plugin does, through
`lerobot_config`) registers the gymnasium id but imports neither mujoco nor the env module.

- `world`          geometry, colours, MJCF generation
- `tasks`          instruction templates and geometric success checks
- `layout`         seeded, solvable initial layouts
- `env`            `RoboDreamerTabletopEnv` (gymnasium)
- `expert`         the scripted privileged-state expert
- `split`          the compositional train / test split (versioned JSON data)
- `make_demos`     the `robodreamer-make-demos` CLI (LeRobotDataset v3)
- `lerobot_config` the `robodreamer_tabletop` EnvConfig for lerobot-eval
- `alignment`      the colour-based plan-alignment score of imagined videos
- `oracle`         oracle video plans from the expert's look-ahead (a diagnostic of the learned parts)
"""

from __future__ import annotations

import gymnasium as gym

GYM_ID = "RoboDreamerTabletop-v0"
_ENTRY_POINT = "lerobot_robodreamer.envs.env:RoboDreamerTabletopEnv"

if GYM_ID not in gym.registry:
    # No max_episode_steps: the env truncates itself at its `episode_length` (default 80), so a TimeLimit
    # wrapper could only disagree with it. `gym.make("lerobot_robodreamer.envs:RoboDreamerTabletop-v0")`
    # imports this module first.
    gym.register(id=GYM_ID, entry_point=_ENTRY_POINT)


def __getattr__(name: str):
    # Lazy access to the heavy classes: `from lerobot_robodreamer.envs import RoboDreamerTabletopEnv`.
    if name == "RoboDreamerTabletopEnv":
        from .env import RoboDreamerTabletopEnv

        return RoboDreamerTabletopEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["GYM_ID", "RoboDreamerTabletopEnv"]
