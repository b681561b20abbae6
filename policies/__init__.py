"""lerobot_policy_robodreamer: the LeRobot plugin entry point (folder `policies/` of the repository).

LeRobot's CLIs import every installed distribution named `lerobot_policy_*` by that exact name. Importing
this package registers, as side effects:
- the policy config `robodreamer` (`--policy.type=robodreamer`),
- the processor step `robodreamer_parse_task` (saved pipelines name their steps by registry name),
- the environment `robodreamer_tabletop` (`--env.type=robodreamer_tabletop`), when its module exists.
"""

from .configuration_robodreamer import RoboDreamerConfig
from .modeling_robodreamer import RoboDreamerPolicy
from .processor_robodreamer import ParseTaskProcessorStep, make_robodreamer_pre_post_processors

import importlib.util as _importlib_util

# The tabletop benchmark's EnvConfig registers itself on import. TODO(lead): make this a plain import
# once lerobot_robodreamer.envs.lerobot_config has landed.
if _importlib_util.find_spec("lerobot_robodreamer.envs") and _importlib_util.find_spec("lerobot_robodreamer.envs.lerobot_config"):
    import lerobot_robodreamer.envs.lerobot_config  # noqa: F401

__all__ = ["RoboDreamerConfig", "RoboDreamerPolicy", "ParseTaskProcessorStep", "make_robodreamer_pre_post_processors"]
