"""benchmarks/recipes/checkpoint_files.py as a command: it sets existing config fields of checkpoints, JSON-typed,
and refuses a field the config does not hold before it writes anything."""

import json
import shutil
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "benchmarks" / "recipes"))
import checkpoint_files  # noqa: E402


def copy_config(tmp_path: Path, name: str) -> Path:
    checkpoint = tmp_path / name
    checkpoint.mkdir()
    shutil.copy(REPO / "checkpoints" / "robodreamer_tabletop_cpu" / "config.json", checkpoint / "config.json")
    return checkpoint


def test_sets_fields_of_every_checkpoint_with_json_types(tmp_path):
    a, b = copy_config(tmp_path, "a"), copy_config(tmp_path, "b")
    checkpoint_files.main([str(a), str(b), "--set", "guidance_scale=2.0", "--set", "track_plan=false"])
    for checkpoint in (a, b):
        config = json.loads((checkpoint / "config.json").read_text())
        assert config["guidance_scale"] == 2.0 and config["track_plan"] is False
        assert config["replan_every"] == 32  # the rest is kept
    assert not list(tmp_path.rglob("*.tmp"))


def test_an_unknown_field_is_refused_and_nothing_is_written(tmp_path):
    a, b = copy_config(tmp_path, "a"), copy_config(tmp_path, "b")
    before = (a / "config.json").read_text()
    with pytest.raises(SystemExit, match="no field 'guidance_scal'"):
        checkpoint_files.main([str(a), str(b), "--set", "guidance_scale=2.0", "--set", "guidance_scal=2.0"])
    assert (a / "config.json").read_text() == before and (b / "config.json").read_text() == before
    with pytest.raises(FileNotFoundError, match="config.json does not exist"):
        checkpoint_files.main([str(tmp_path / "missing"), "--set", "guidance_scale=2.0"])


def test_a_field_of_the_config_class_that_an_older_config_lacks_can_be_set(tmp_path):
    a = copy_config(tmp_path, "a")
    config = json.loads((a / "config.json").read_text())
    config.pop("plan_select", None)  # saved before the field existed
    (a / "config.json").write_text(json.dumps(config))
    checkpoint_files.main([str(a), "--set", "plan_select=grounding", "--set", "plan_samples=6"])
    config = json.loads((a / "config.json").read_text())
    assert config["plan_select"] == "grounding" and config["plan_samples"] == 6
