"""lerobot_policy_robodreamer: the LeRobot plugin entry point (folder `policies/` of the repository).

LeRobot's CLIs import every installed distribution named `lerobot_policy_*` by that exact name. Importing
this package registers, as side effects:
- the policy config `robodreamer` (`--policy.type=robodreamer`),
- the policy config `robodreamer_image_bc` (`--policy.type=robodreamer_image_bc`), the paper's Image-BC
  baseline (image + instruction + state -> an action chunk; LeRobot's default processors, no own steps),
- the processor step `robodreamer_parse_task` (saved pipelines name their steps by registry name),
- the optimizer config `robodreamer_adamw` (both policies' preset: LeRobot's AdamW with PyTorch's fused kernel),
- the environment `robodreamer_tabletop` (`--env.type=robodreamer_tabletop`).

It also shortens the warning LeRobot logs where torchcodec cannot load (no system FFmpeg) to one line
instead of the whole error text (`lerobot_robodreamer.video_backend`).
"""

from .configuration_robodreamer import RoboDreamerConfig
from .modeling_robodreamer import RoboDreamerPolicy
from .processor_robodreamer import ParseTaskProcessorStep, make_robodreamer_pre_post_processors
from .configuration_image_bc import ImageBCConfig
from .modeling_image_bc import ImageBCPolicy
from .processor_image_bc import make_robodreamer_image_bc_pre_post_processors

# The tabletop benchmark's EnvConfig (`robodreamer_tabletop`) registers itself on import; the module is
# import-light (no mujoco until envs are created).
import lerobot_robodreamer.envs.lerobot_config  # noqa: E402,F401
from lerobot_robodreamer.video_backend import shorten_torchcodec_warning  # noqa: E402

# Before LeRobot parses its config: `--dataset.video_backend`'s default tries torchcodec (see the module).
shorten_torchcodec_warning()

__all__ = [
    "RoboDreamerConfig", "RoboDreamerPolicy", "ParseTaskProcessorStep", "make_robodreamer_pre_post_processors",
    "ImageBCConfig", "ImageBCPolicy", "make_robodreamer_image_bc_pre_post_processors",
]
