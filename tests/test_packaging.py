"""The wheel maps the repository folders onto namespaced import names and leaves nothing generic behind."""

import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_distribution_name_is_the_one_lerobot_discovers():
    assert PYPROJECT["project"]["name"] == "lerobot_policy_robodreamer"


def test_every_package_folder_is_listed():
    setuptools_cfg = PYPROJECT["tool"]["setuptools"]
    listed = set(setuptools_cfg["packages"])
    expected = set()
    for import_name, folder in setuptools_cfg["package-dir"].items():
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder)
            expected.add(".".join([import_name, *rel.parts]))
    assert expected == listed


def test_no_generic_top_level_names_are_importable_outside_the_repo(tmp_path):
    code = (
        "import importlib.util as u, json;"
        "print(json.dumps({n: u.find_spec(n) is not None for n in "
        "['policies', 'dataset_converters', 'lerobot_policy_robodreamer', 'lerobot_robodreamer', 'lerobot_robodreamer_converters']}))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, check=True)
    import json

    found = json.loads(out.stdout)
    assert found == {"policies": False, "dataset_converters": False, "lerobot_policy_robodreamer": True,
                     "lerobot_robodreamer": True, "lerobot_robodreamer_converters": True}
