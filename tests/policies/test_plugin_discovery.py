"""LeRobot must find the plugin by itself, in a fresh interpreter that has not imported it."""

import json
import subprocess
import sys

DISCOVERY = r"""
import json, sys
from lerobot.utils.import_utils import register_third_party_plugins
assert "lerobot_policy_robodreamer" not in sys.modules
register_third_party_plugins()
from lerobot.configs.policies import PreTrainedConfig
from lerobot.envs.configs import EnvConfig
from lerobot.optim import OptimizerConfig
from lerobot.policies.factory import get_policy_class, make_pre_post_processors
from lerobot.processor.pipeline import ProcessorStepRegistry
cfg_cls = PreTrainedConfig.get_choice_class("robodreamer")
out = {
    "config": cfg_cls.__module__ + "." + cfg_cls.__name__,
    "policy": get_policy_class("robodreamer").__name__,
    "step": "robodreamer_parse_task" in ProcessorStepRegistry.list(),
    "envs": sorted(EnvConfig.get_known_choices()),
    "optimizers": sorted(OptimizerConfig.get_known_choices()),
}
print("RESULT" + json.dumps(out))
"""


def test_plugin_is_discovered_in_a_fresh_process(tmp_path):
    proc = subprocess.run([sys.executable, "-c", DISCOVERY], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = json.loads(proc.stdout.split("RESULT", 1)[1])
    assert result["config"] == "lerobot_policy_robodreamer.configuration_robodreamer.RoboDreamerConfig"
    assert result["policy"] == "RoboDreamerPolicy"
    assert result["step"] is True
    assert "robodreamer_tabletop" in result["envs"]
    assert "robodreamer_adamw" in result["optimizers"]  # the preset's type, which a resumed run's config names
