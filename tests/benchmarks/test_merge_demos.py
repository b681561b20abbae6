"""benchmarks/recipes/merge_demos.py: two demonstration datasets become one LeRobotDataset, every episode kept."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.constants import ACTION

from lerobot_robodreamer.dataset_meta import read_components_file
from lerobot_robodreamer.envs import make_demos
from lerobot_robodreamer.language import parse_instruction

REPO = Path(__file__).resolve().parents[2]
PUSH = "push red block near blue block"


def load_script():
    spec = importlib.util.spec_from_file_location("merge_demos", REPO / "benchmarks" / "recipes" / "merge_demos.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def demos(root: Path, split: str, episodes: int, seed: int) -> LeRobotDataset:
    make_demos.main(["--split", split, "--episodes", str(episodes), "--seed", str(seed), "--no-video",
                     "--image-size", "32", "--output", str(root)])
    return LeRobotDataset("local/robodreamer_tabletop", root=root)


def test_merged_demos_hold_both_datasets_episodes_and_their_tasks_components(tmp_path):
    first, second = demos(tmp_path / "a", "train", 2, 1), demos(tmp_path / "b", PUSH, 2, 2)
    merged_root = load_script().merge_demos(tmp_path / "merged", [tmp_path / "a", tmp_path / "b"])
    merged = LeRobotDataset("local/robodreamer_tabletop", root=merged_root)
    assert merged.num_episodes == 4 and merged.num_frames == first.num_frames + second.num_frames
    # the second dataset's episodes follow the first's, with their own actions and tasks
    actions = np.asarray(merged.hf_dataset.with_format("numpy")[ACTION])
    np.testing.assert_array_equal(actions[first.num_frames:], np.asarray(second.hf_dataset.with_format("numpy")[ACTION]))
    assert merged[first.num_frames]["task"] == PUSH
    tasks = set(first.meta.tasks.index) | {PUSH}
    assert read_components_file(merged_root) == {t: parse_instruction(t) for t in tasks}


def test_merge_refuses_an_existing_output_and_a_folder_that_is_no_dataset(tmp_path):
    script = load_script()
    demos(tmp_path / "a", PUSH, 1, 0)
    (tmp_path / "taken").mkdir()
    with pytest.raises(FileExistsError, match="taken"):
        script.merge_demos(tmp_path / "taken", [tmp_path / "a", tmp_path / "a"])
    with pytest.raises(FileNotFoundError, match="nowhere"):
        script.merge_demos(tmp_path / "out", [tmp_path / "a", tmp_path / "nowhere"])
    assert not (tmp_path / "out").exists()


def test_statistics_from_a_checkpoint_replace_the_merged_state_and_action_statistics(tmp_path):
    import json

    from safetensors.numpy import load_file

    checkpoint = REPO / "checkpoints" / "robodreamer_tabletop_cpu"
    demos(tmp_path / "a", PUSH, 1, 0), demos(tmp_path / "b", PUSH, 1, 1)
    load_script().main([str(tmp_path / "m"), str(tmp_path / "a"), str(tmp_path / "b"), "--statistics-from", str(checkpoint)])
    saved = load_file(next(checkpoint.glob("policy_preprocessor_step_*_normalizer_processor.safetensors")))
    stats = json.loads((tmp_path / "m" / "meta" / "stats.json").read_text())
    np.testing.assert_allclose(stats["action"]["std"], saved["action.std"])
    own = json.loads((tmp_path / "m" / "meta" / "robodreamer_own_stats.json").read_text())
    assert not np.allclose(own["action"]["std"], saved["action.std"])  # the merge's own, kept beside them
    assert "observation.image" in stats  # the other features' statistics stay the merge's
