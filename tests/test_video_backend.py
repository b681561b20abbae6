"""Where torchcodec cannot load, LeRobot falls back to PyAV with one line instead of the whole error text."""

import json
import os
import subprocess
import sys
from pathlib import Path

# Runs in a fresh interpreter with a stand-in `torchcodec` first on the path; prints what LeRobot then does.
PROBE = """
import json, logging, sys
from lerobot_robodreamer.video_backend import shorten_torchcodec_warning
from lerobot.utils.import_utils import get_safe_default_video_backend
records = []
handler = logging.Handler()
handler.emit = records.append
logging.getLogger("lerobot.utils.import_utils").addHandler(handler)
{before}
shorten_torchcodec_warning()
backend = get_safe_default_video_backend()
print(json.dumps({"backend": backend, "log_lines": sum(len(r.getMessage().splitlines()) for r in records),
                  "blocked": sys.modules.get("torchcodec", 0) is None}))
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


def test_unloadable_torchcodec_makes_lerobot_log_one_line(tmp_path):
    traceback = "\\n".join(["Could not load libtorchcodec. Likely causes:"] + [f"  line {i}" for i in range(100)])
    result = probe(tmp_path, f'raise RuntimeError("{traceback}")\n')
    assert result == {"backend": "pyav", "log_lines": 1, "blocked": False}  # torchcodec itself is left alone


def test_loadable_torchcodec_is_left_alone(tmp_path):
    result = probe(tmp_path, "")
    assert result == {"backend": "torchcodec", "log_lines": 0, "blocked": False}


def test_importing_the_plugin_installs_the_filter(tmp_path):
    """LeRobot's CLIs import the plugin before they parse their config (where the default backend is chosen)."""
    unloadable = 'raise RuntimeError("Could not load libtorchcodec.\\nline 2\\nline 3")\n'
    result = probe(tmp_path, unloadable, before="import lerobot_policy_robodreamer")
    assert result == {"backend": "pyav", "log_lines": 1, "blocked": False}


def test_the_datasets_torch_formatter_still_works():
    """Hiding torchcodec in sys.modules broke `datasets`' torch format (it imports torchcodec.decoders)."""
    import datasets

    import lerobot_policy_robodreamer  # noqa: F401

    rows = datasets.Dataset.from_dict({"x": [[1.0, 2.0]]}).with_format("torch")
    assert rows[0]["x"].tolist() == [1.0, 2.0]
