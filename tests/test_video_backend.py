"""A torchcodec that cannot load is hidden, so LeRobot falls back to PyAV with one line instead of a traceback."""

import json
import os
import subprocess
import sys
from pathlib import Path

# Runs in a fresh interpreter with a stand-in `torchcodec` first on the path; prints what LeRobot then does.
PROBE = """
import json, logging, sys
from lerobot_robodreamer.video_backend import hide_unloadable_torchcodec
from lerobot.utils.import_utils import get_safe_default_video_backend
records = []
handler = logging.Handler()
handler.emit = records.append
logging.getLogger("lerobot.utils.import_utils").addHandler(handler)
{before}
hidden = hide_unloadable_torchcodec()
backend = get_safe_default_video_backend()
print(json.dumps({"hidden": hidden, "backend": backend, "blocked": sys.modules.get("torchcodec", 0) is None,
                  "log_lines": sum(len(r.getMessage().splitlines()) for r in records)}))
"""


def probe(tmp_path: Path, torchcodec_init: str, before: str = "") -> dict:
    fake = tmp_path / "fake" / "torchcodec"
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text(torchcodec_init)
    paths = [str(fake.parent), *filter(None, [os.environ.get("PYTHONPATH")])]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(paths)}
    code = PROBE.replace("{before}", before)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_unloadable_torchcodec_is_hidden_and_lerobot_logs_one_line(tmp_path):
    traceback = "\\n".join(["Could not load libtorchcodec. Likely causes:"] + [f"  line {i}" for i in range(100)])
    result = probe(tmp_path, f'raise RuntimeError("{traceback}")\n')
    assert result == {"hidden": True, "backend": "pyav", "blocked": True, "log_lines": 1}


def test_loadable_torchcodec_is_left_alone(tmp_path):
    result = probe(tmp_path, "")
    assert result == {"hidden": False, "backend": "torchcodec", "blocked": False, "log_lines": 0}


def test_importing_the_plugin_hides_it(tmp_path):
    """LeRobot's CLIs import the plugin before they parse their config (where the default backend is chosen)."""
    unloadable = 'raise RuntimeError("Could not load libtorchcodec.")\n'
    result = probe(tmp_path, unloadable, before="import lerobot_policy_robodreamer")
    assert result["blocked"] and result["backend"] == "pyav" and result["log_lines"] == 1
