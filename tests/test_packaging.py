"""The wheel maps the repository folders onto namespaced import names and leaves nothing generic behind."""

import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_distribution_name_is_the_one_lerobot_discovers():
    assert PYPROJECT["project"]["name"] == "lerobot_policy_robodreamer"


def test_every_package_folder_is_listed():
    """Folders with an `__init__.py` or with data files (setuptools warns about unlisted data folders)."""
    setuptools_cfg = PYPROJECT["tool"]["setuptools"]
    listed = set(setuptools_cfg["packages"])
    expected = set()
    for import_name, folder in setuptools_cfg["package-dir"].items():
        for path in (ROOT / folder).rglob("*"):
            if path.is_file() and "__pycache__" not in path.parts and path.suffix != ".pyc":
                rel = path.parent.relative_to(ROOT / folder)
                expected.add(".".join([import_name, *rel.parts]))
    assert expected == listed


def test_wheel_ships_the_split_files_without_setuptools_warnings(tmp_path):
    """Builds the wheel from a copy of the sources, offline (no build isolation: the venv's setuptools)."""
    source = tmp_path / "src"
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for folder in PYPROJECT["tool"]["setuptools"]["package-dir"].values():
        shutil.copytree(ROOT / folder, source / folder, ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, source / name)
    build = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index", "-v",
         "-w", str(tmp_path / "wheel"), str(source)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert build.returncode == 0, build.stdout + build.stderr
    log = build.stdout + build.stderr
    assert "Warning" not in log and "would be ignored" not in log, log
    (wheel,) = (tmp_path / "wheel").glob("*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    split_files = (ROOT / "lerobot_robodreamer" / "envs" / "splits").glob("*.json")
    splits = {f"lerobot_robodreamer/envs/splits/{path.name}" for path in split_files}
    assert splits and splits <= names, sorted(splits - names)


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
